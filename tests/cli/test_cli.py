"""The mrlab command: ingest, runs ls/show/export, tokens; errors exit non-zero with one line."""

from __future__ import annotations

import json

import pytest

from mrlab.cli.main import main
from tests.helpers import bench_csv


@pytest.fixture
def env(tmp_path, monkeypatch):
    monkeypatch.setenv("MRLAB_DATA_DIR", str(tmp_path / "data"))
    return tmp_path


def test_ingest_list_show_export(env, capsys):
    csv = env / "run.csv"
    csv.write_bytes(bench_csv(1000))
    assert main(["ingest", str(csv), "--rig", "rig-a", "--kind", "trapezoid", "--tubing-ft", "15"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["created"] is True
    run_id = out["run_id"]
    assert main(["ingest", str(csv), "--rig", "rig-a"]) == 0
    assert json.loads(capsys.readouterr().out) == {"run_id": run_id, "created": False, "warnings": []}
    assert main(["runs", "ls", "--rig", "rig-a"]) == 0
    assert run_id in capsys.readouterr().out
    assert main(["runs", "show", run_id]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown["kind"] == "trapezoid" and abs(shown["tubing_length_m"] - 4.572) < 1e-9
    assert main(["runs", "export", run_id, "--topic", "/slave/actuators", "--end", "0.1", "--out", str(env / "s.csv")]) == 0
    lines = (env / "s.csv").read_text().splitlines()
    assert lines[0] == "t_s,q1_m,q2_m,z_m" and len(lines) == 101
    assert main(["runs", "export", run_id, "--out", str(env / "r.mcap")]) == 0
    assert (env / "r.mcap").read_bytes()[:8] == b"\x89MCAP0\r\n"


def test_bad_file_exits_nonzero_with_a_message(env, capsys):
    bad = env / "bad.csv"
    bad.write_text("t_s,slave_q1_mm\n0,1\n0,2\n")
    assert main(["ingest", str(bad), "--rig", "r"]) == 2
    err = capsys.readouterr().err
    assert "row 2" in err and "duplicate timestamp" in err and "Traceback" not in err
    assert main(["ingest", str(env / "missing.csv"), "--rig", "r"]) == 2
    assert main(["ingest", str(bad), "--rig", "r", "--kind", "nope"]) == 2
    assert main(["runs", "show", "run_nope"]) == 2


def test_token_create_list_revoke(env, capsys):
    assert main(["token", "create", "--name", "rig-a", "--scope", "read,upload"]) == 0
    bearer = capsys.readouterr().out.strip()
    assert bearer.startswith("mrlab_")
    assert main(["token", "ls"]) == 0
    listing = capsys.readouterr().out
    assert "rig-a" in listing and bearer.split("_", 2)[2] not in listing  # the secret is never shown
    assert main(["token", "revoke", "rig-a"]) == 0
    assert main(["token", "create", "--name", "x", "--scope", "fly"]) == 2
