"""The mrlab command: ingest, runs ls/show/export, tokens; errors exit non-zero with one line."""

from __future__ import annotations

import json

import pytest

from mrlab.cli import exits
from mrlab.cli.main import main
from tests.helpers import bench_csv


@pytest.fixture
def env(tmp_path, monkeypatch):
    monkeypatch.setenv("MRLAB_DATA_DIR", str(tmp_path / "data"))
    return tmp_path


def test_ingest_list_show_export(env, capsys):
    csv = env / "run.csv"
    csv.write_bytes(bench_csv(1000))
    assert main(["ingest", str(csv), "--rig", "rig-a", "--kind", "trapezoid", "--tubing-ft", "15", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["created"] is True
    run_id = out["run_id"]
    assert main(["ingest", str(csv), "--rig", "rig-a", "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert {k: again[k] for k in ("run_id", "created", "warnings")} == {"run_id": run_id, "created": False, "warnings": []}
    assert again["run"]["id"] == run_id and again["run"]["scan"] is None
    assert main(["runs", "ls", "--rig", "rig-a"]) == 0
    assert run_id in capsys.readouterr().out
    assert main(["runs", "show", run_id]) == 0
    table = capsys.readouterr().out
    assert run_id in table and "trapezoid" in table and "/slave/actuators" in table
    assert main(["runs", "show", run_id, "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown["kind"] == "trapezoid" and abs(shown["tubing_length_m"] - 4.572) < 1e-9
    assert main(["runs", "export", run_id, "--topic", "/slave/actuators", "--end", "0.1", "--out", str(env / "s.csv")]) == 0
    lines = (env / "s.csv").read_text().splitlines()
    assert lines[0] == "t_s,q1_m" and len(lines) == 101  # only the recorded fields
    assert main(["runs", "export", run_id, "--out", str(env / "r.mcap")]) == 0
    assert (env / "r.mcap").read_bytes()[:8] == b"\x89MCAP0\r\n"
    assert main(["runs", "export", run_id, "--topic", "/slave/actuators", "--out", str(env / "all.csv")]) == 0
    assert len((env / "all.csv").read_text().splitlines()) == 1001


def test_topic_csv_in_windows_is_the_whole_read(tmp_path):
    """write_csv reads a window at a time: the same rows as one read, header once."""
    import io

    from mrlab.store.topics import read_window, write_csv
    from tests.replay.replay_helpers import staircase_signals, write_run_mcap

    run = staircase_signals(duration_s=12.0)
    mcap = write_run_mcap(tmp_path / "r.mcap", run)
    t0 = int(run.topics["/slave/actuators"].t_ns[0])
    t_end = int(run.topics["/slave/actuators"].t_ns[-1])
    whole = read_window(mcap, "/slave/actuators", run_start_ns=t0).to_csv()
    out = io.StringIO()
    rows = write_csv(mcap, "/slave/actuators", out, run_start_ns=t0, run_end_ns=t_end, block_s=1.7)
    assert out.getvalue() == whole and rows == 12_000
    empty = io.StringIO()
    assert write_csv(mcap, "/slave/actuators", empty, run_start_ns=t0, run_end_ns=t_end, start_s=100, end_s=101) == 0
    assert empty.getvalue().splitlines() == [whole.splitlines()[0]]


def test_bad_file_exits_nonzero_with_a_message(env, capsys):
    bad = env / "bad.csv"
    bad.write_text("t_s,slave_q1_mm\n0,1\n0,2\n")
    assert main(["ingest", str(bad), "--rig", "r"]) == exits.BAD_INPUT
    err = capsys.readouterr().err
    assert "row 2" in err and "duplicate timestamp" in err and "Traceback" not in err
    assert main(["ingest", str(env / "missing.csv"), "--rig", "r"]) == exits.NOT_FOUND
    assert main(["ingest", str(bad), "--rig", "r", "--kind", "nope"]) == exits.BAD_INPUT
    assert main(["runs", "show", "run_nope"]) == exits.NOT_FOUND
    assert main(["ingest", str(bad)]) == exits.BAD_INPUT
    assert "field 'rig': required" in capsys.readouterr().err
    assert main(["ingest", str(bad), "--rigg", "r"]) == exits.USAGE
    assert "No such option '--rigg'. Did you mean '--rig'?" in capsys.readouterr().err


def test_token_create_list_revoke(env, capsys):
    assert main(["token", "create", "--name", "rig-a", "--scope", "read,upload"]) == 0
    bearer = capsys.readouterr().out.strip()
    assert bearer.startswith("mrlab_")
    assert main(["token", "ls"]) == 0
    listing = capsys.readouterr().out
    assert "rig-a" in listing and bearer.split("_", 2)[2] not in listing  # the secret is never shown
    assert main(["token", "revoke", "rig-a"]) == 0
    assert main(["token", "create", "--name", "x", "--scope", "fly"]) == exits.BAD_INPUT
