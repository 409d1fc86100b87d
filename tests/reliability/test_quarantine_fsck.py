"""A catalog that lost rows (restored from an older backup, a commit rolled back at
power loss): start-up quarantines the files it does not name, never deletes them;
`mrlab fsck` reports them, --recatalogue brings valid runs back, --remove deletes."""

from __future__ import annotations

import contextlib
import io
import json
import os
from dataclasses import dataclass

from mrlab.ingest.meta import RunMeta
from mrlab.services import Services
from mrlab.settings import Settings
from mrlab.store.catalog.tables import Channel, Job, Run, Upload
from tests.helpers import bench_csv
from tests.reliability.durability import catalog_matches_files, contents, lost


@dataclass
class _Out:
    returncode: int
    stdout: str
    stderr: str


def _fsck(data, *args) -> _Out:
    """`mrlab fsck --json ARGS` on `data`, in this process (the CLI's own code path)."""
    from mrlab.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    old = os.environ.get("MRLAB_DATA_DIR")
    os.environ["MRLAB_DATA_DIR"] = str(data)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(["fsck", "--json", *args])
    finally:
        if old is None:
            os.environ.pop("MRLAB_DATA_DIR")
        else:
            os.environ["MRLAB_DATA_DIR"] = old
    return _Out(code, out.getvalue(), err.getvalue())


def _forget(svc, run_id: str) -> None:
    """The catalog loses a run and its upload, as a restore of an older backup would."""
    with svc.catalog.session() as s:
        run = s.get(Run, run_id)
        upload_id = run.upload_id
        s.query(Job).filter(Job.run_id == run_id).delete()
        s.query(Channel).filter(Channel.run_id == run_id).delete()
        s.delete(run)
        s.flush()
        s.delete(s.get(Upload, upload_id))


def test_lost_rows_are_quarantined_reported_and_recatalogued(tmp_path):
    data = tmp_path / "data"
    svc = Services(Settings(data_dir=data, auto_validate=False))
    ids = []
    for seed in range(2):
        csv = tmp_path / f"r{seed}.csv"
        csv.write_bytes(bench_csv(800, seed=seed))
        ids.append(svc.ingest_now(svc.ingestor.accept_path(csv), RunMeta(rig="bench-a", operator="kim")).run_id)
    with svc.catalog.session() as s:
        kept = {c: getattr(s.get(Run, ids[1]), c) for c in ("start_ns", "mcap_bytes", "message_count", "operator")}
    _forget(svc, ids[1])
    before = contents(data)
    svc.shutdown()

    svc = Services(Settings(data_dir=data, auto_validate=False))
    report = svc.startup()
    svc.shutdown()
    assert len(report.quarantined) == 2 and all(k.startswith("quarantine/") for k in report.quarantined)
    assert lost(before, contents(data)) == 0  # moved, not deleted
    entry = [json.loads(x) for x in (data / "recovery.log").read_text().splitlines()][-1]
    assert entry["event"] == "quarantined_files" and "no catalog row names them" in entry["why"]

    found = _fsck(data)
    assert found.returncode == 5, found.stderr
    doc = json.loads(found.stdout)
    assert sorted(doc["quarantined"]) == sorted(report.quarantined) and not doc["clean"]

    fixed = _fsck(data, "--recatalogue")
    assert fixed.returncode == 0, fixed.stdout + fixed.stderr
    assert [r["run"] for r in json.loads(fixed.stdout)["recatalogued"]] == [ids[1]]
    svc = Services(Settings(data_dir=data, auto_validate=False))
    try:
        with svc.catalog.session() as s:
            run = s.get(Run, ids[1])
            assert {c: getattr(run, c) for c in kept} == kept and run.upload_id is not None
        assert catalog_matches_files(svc) == []
    finally:
        svc.shutdown()
    assert lost(before, contents(data)) == 0
    assert _fsck(data).returncode == 0


def test_fsck_reports_missing_and_mismatched_files_and_removes_on_request(tmp_path):
    data = tmp_path / "data"
    svc = Services(Settings(data_dir=data, auto_validate=False))
    csv = tmp_path / "r.csv"
    csv.write_bytes(bench_csv(800))
    rid = svc.ingest_now(svc.ingestor.accept_path(csv), RunMeta(rig="bench-a")).run_id
    with svc.catalog.session() as s:
        run = s.get(Run, rid)
        upload = s.get(Upload, run.upload_id)
        run_key, up_key = run.mcap_path, upload.path
    svc.shutdown()
    (data / up_key).write_bytes((data / up_key).read_bytes()[:-10] + b"0123456789")  # same size, other bytes
    stray = data / "runs" / "run_stray.mcap"
    stray.write_bytes(b"not an mcap")
    doc = json.loads((out := _fsck(data)).stdout)
    assert out.returncode == 5
    assert [m["what"] for m in doc["mismatched"]] == ["sha256"] and doc["unnamed"] == ["runs/run_stray.mcap"]
    assert json.loads(_fsck(data, "--quick").stdout)["mismatched"] == []  # no hashing
    refused = json.loads(_fsck(data, "--recatalogue").stdout)["refused"]
    assert refused and "not a valid run file" in refused[0]["why"] and stray.exists()
    removed = _fsck(data, "--remove")
    assert json.loads(removed.stdout)["removed"] == ["runs/run_stray.mcap"] and not stray.exists()
    (data / run_key).unlink()
    doc = json.loads((out := _fsck(data, "--quick")).stdout)
    assert out.returncode == 5 and doc["missing"] == [{"row": rid, "kind": "run", "file": run_key}]
