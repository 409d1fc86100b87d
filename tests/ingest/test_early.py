"""`mrlab ingest FILE`'s early copy and parse (`ingest.early`): the same run, rows and
refusals as the ingest that copies then parses, bounded read-ahead, no temp left over."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from mrlab.cli.main import main
from mrlab.ingest import early, sources
from mrlab.ingest.columns import Profile
from mrlab.ingest.limits import DEFAULT as DEFAULT_LIMITS
from mrlab.ingest.limits import Limits
from mrlab.store.files import LocalStore
from tests.helpers import bench_csv

EPOCH = "1700000000"  # a fixed t = 0, so two ingests of one file write the same bytes


@pytest.fixture
def small_blocks(monkeypatch):
    """~1 MB parse blocks (a 4 MB CSV is several) and a read-ahead bound below one block."""
    monkeypatch.setattr(sources, "BLOCK_BYTES", 0)
    monkeypatch.setenv("MRLAB_MAX_LINE_BYTES", str(1 << 20))
    monkeypatch.setattr(early, "AHEAD_BYTES", 1)


def _ingest(data: Path, csv: Path, capsys, monkeypatch, *, use_early: bool) -> tuple[int, dict | str]:
    monkeypatch.setenv("MRLAB_DATA_DIR", str(data))
    taken: list[bool] = []
    real_take = early.take

    def spy(*a, **k):
        src = real_take(*a, **k)
        taken.append(src is not None)
        return src

    monkeypatch.setattr(early, "take", spy)
    if not use_early:
        monkeypatch.setattr("mrlab.cli.runs._early", lambda *a, **k: None)
    code = main(["ingest", str(csv), "--rig", "rig-e", "--kind", "free", "--clock-epoch", EPOCH, "--json"])
    out = capsys.readouterr()
    monkeypatch.undo()
    assert taken == ([use_early] if code == 0 or taken else [])
    return code, (json.loads(out.out) if code == 0 else out.err)


def _rows(data: Path) -> dict[str, list[tuple]]:
    """The catalog rows an ingest wrote (times of day left out)."""
    import sqlite3

    con = sqlite3.connect(data / "catalog.sqlite")
    try:
        out = {}
        for table in ("runs", "channels", "uploads", "jobs", "validations"):
            cur = con.execute(f"SELECT * FROM {table}")
            cols = [d[0] for d in cur.description]
            keep = [i for i, c in enumerate(cols) if not c.endswith("_at") and c not in ("id", "lease_until", "claimed_by")]
            out[table] = sorted(tuple(str(r[i]) for i in keep) for r in cur.fetchall())
        return out
    finally:
        con.close()


def test_early_parse_writes_the_same_run_file_and_rows(tmp_path, capsys, monkeypatch, small_blocks):
    csv = tmp_path / "run.csv"
    csv.write_bytes(bench_csv(40000))
    code_a, a = _ingest(tmp_path / "a", csv, capsys, monkeypatch, use_early=True)
    monkeypatch.setattr(sources, "BLOCK_BYTES", 0)
    monkeypatch.setenv("MRLAB_MAX_LINE_BYTES", str(1 << 20))
    code_b, b = _ingest(tmp_path / "b", csv, capsys, monkeypatch, use_early=False)
    assert code_a == code_b == 0
    assert isinstance(a, dict) and isinstance(b, dict)
    assert a["run_id"] == b["run_id"] and a["created"] and b["created"]
    strip = {"created_at", "validated_at"}
    assert {k: v for k, v in a["run"].items() if k not in strip} == {k: v for k, v in b["run"].items() if k not in strip}
    rid = a["run_id"]
    assert (tmp_path / "a" / "runs" / f"{rid}.mcap").read_bytes() == (tmp_path / "b" / "runs" / f"{rid}.mcap").read_bytes()
    assert _rows(tmp_path / "a") == _rows(tmp_path / "b")
    assert list((tmp_path / "a" / "tmp").iterdir()) == []


def test_a_bad_row_is_refused_the_same_and_leaves_nothing(tmp_path, capsys, monkeypatch, small_blocks):
    lines = bench_csv(40000).decode().splitlines(keepends=True)
    cells = lines[30001].split(",")
    cells[2] = ""  # an empty cell in a late block
    lines[30001] = ",".join(cells)
    csv = tmp_path / "bad.csv"
    csv.write_text("".join(lines))
    code_a, err_a = _ingest(tmp_path / "a", csv, capsys, monkeypatch, use_early=True)
    monkeypatch.setattr(sources, "BLOCK_BYTES", 0)
    monkeypatch.setenv("MRLAB_MAX_LINE_BYTES", str(1 << 20))
    code_b, err_b = _ingest(tmp_path / "b", csv, capsys, monkeypatch, use_early=False)
    assert code_a == code_b != 0
    assert err_a == err_b and "30001" in str(err_a)
    for d in ("a", "b"):
        assert list((tmp_path / d / "tmp").iterdir()) == [] and list((tmp_path / d / "runs").iterdir()) == []
        assert list((tmp_path / d / "uploads").iterdir()) == []


def test_a_second_ingest_of_the_same_bytes_leaves_no_temp(tmp_path, capsys, monkeypatch):
    csv = tmp_path / "run.csv"
    csv.write_bytes(bench_csv(3000))
    monkeypatch.setenv("MRLAB_DATA_DIR", str(tmp_path / "d"))
    args = ["ingest", str(csv), "--rig", "rig-e", "--kind", "free", "--json"]
    assert main(args) == 0 and json.loads(capsys.readouterr().out)["created"]
    assert main(args) == 0 and not json.loads(capsys.readouterr().out)["created"]
    assert list((tmp_path / "d" / "tmp").iterdir()) == []
    assert early._offered == {}


def _started(tmp_path: Path, rows: int, **kw) -> tuple[early.EarlyIngest, LocalStore]:
    csv = tmp_path / "run.csv"
    csv.write_bytes(bench_csv(rows))
    store = LocalStore(tmp_path / "data")
    return early.EarlyIngest(csv, store, kw.pop("limits", DEFAULT_LIMITS), None, **kw).start(), store


def test_taken_only_for_the_same_bytes_read_the_same_way(tmp_path):
    e, _ = _started(tmp_path, 2000)
    try:
        tmp, sha = e.copied()
        assert tmp.read_bytes() == (tmp_path / "run.csv").read_bytes()
        other = Profile("p", {"t_s": "time_s"}, frozenset())
        assert early.take("0" * 64, "csv", "run.csv", DEFAULT_LIMITS, None) is None  # other bytes
        assert early.take(sha, "parquet", "run.csv", DEFAULT_LIMITS, None) is None
        assert early.take(sha, "csv", "other.csv", DEFAULT_LIMITS, None) is None  # messages name the file
        assert early.take(sha, "csv", "run.csv", Limits(columns=9), None) is None
        assert early.take(sha, "csv", "run.csv", DEFAULT_LIMITS, other) is None
        src = early.take(sha, "csv", "run.csv", DEFAULT_LIMITS, None)
        assert src is not None and src.names[0] == "t_s"
        assert early.take(sha, "csv", "run.csv", DEFAULT_LIMITS, None) is None  # once only
        blocks = list(src.blocks(e.types))
        assert sum(len(b) for b in blocks) == 2000
    finally:
        e.close()
    assert early._offered == {}


def test_read_ahead_is_bounded(tmp_path, monkeypatch):
    monkeypatch.setattr(sources, "BLOCK_BYTES", 0)
    e, _ = _started(tmp_path, 40000, limits=Limits(line_bytes=1 << 20), ahead_bytes=1)
    try:
        e.copied()
        time.sleep(0.3)  # the worker would parse the whole file by now if it were not held back
        assert len(e._items) == 1
        src = early.take(e.sha256, "csv", "run.csv", Limits(line_bytes=1 << 20), None)
        assert src is not None
        blocks = list(src.blocks(e.types))
        assert len(blocks) > 3 and sum(len(b) for b in blocks) == 40000
    finally:
        e.close()


def test_closed_before_it_is_accepted_leaves_no_temp(tmp_path):
    e, store = _started(tmp_path, 40000)
    e.close()
    assert list(store.tmp_dir.iterdir()) == []
    e2, store2 = _started(tmp_path, 2000)
    e2.copied()
    e2.close()  # handed over: accepting it owns the copy
    assert e2.tmp.exists()


def test_the_early_copy_and_everything_after_are_private(tmp_path, capsys, monkeypatch):
    """Started with an open umask, the CLI ingest's folders are 0700 and its files 0600
    (the early copy is made before `Services` tightens the folder)."""
    import os
    import stat

    old = os.umask(0o022)
    try:
        csv = tmp_path / "run.csv"
        csv.write_bytes(bench_csv(3000))
        monkeypatch.setenv("MRLAB_DATA_DIR", str(tmp_path / "new" / "data"))
        assert main(["ingest", str(csv), "--rig", "rig-e", "--kind", "free", "--json"]) == 0
        capsys.readouterr()
    finally:
        os.umask(old)
    for p in [tmp_path / "new", *(tmp_path / "new").rglob("*")]:
        mode = stat.S_IMODE(p.lstat().st_mode)
        assert mode & 0o077 == 0, (p, oct(mode))


def test_the_collector_is_back_on_after_an_ingest_refused_at_start(tmp_path, capsys, monkeypatch):
    """The start-up runs without garbage collection; an in-process caller gets it back
    whether the ingest ran or was refused before the service was up."""
    import gc

    csv = tmp_path / "run.csv"
    csv.write_bytes(bench_csv(500))
    monkeypatch.setenv("MRLAB_DATA_DIR", str(tmp_path / "d"))
    assert main(["ingest", str(csv), "--rig", "r", "--kind", "nosuchkind"]) != 0
    assert gc.isenabled()
    assert main(["ingest", str(csv), "--rig", "r", "--kind", "free"]) == 0
    assert gc.isenabled()
    capsys.readouterr()
