"""`mrlab simulate`: the subcommand stores a simulated run in the catalog (and copies its MCAP)."""

from __future__ import annotations

import json

import pytest

from mrlab.cli.main import main


@pytest.fixture
def env(tmp_path, monkeypatch):
    monkeypatch.setenv("MRLAB_DATA_DIR", str(tmp_path / "data"))
    return tmp_path


def test_simulate_stores_a_readable_simulated_run(env, capsys):
    from mrlab.store.mcap.reader import read_run

    out = env / "vf.mcap"
    assert main(["simulate", "--protocol", "virtual_fixture", "--tubing-ft", "40", "--seed", "2", "--out", str(out),
                 "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["verdict"] in ("pass", "fail", "inconclusive")  # validated on creation
    run = read_run(out)
    assert run.metadata["simulated"] == "true"
    assert run.metadata["protocol"] == "virtual_fixture" and run.metadata["kind"] == "virtual_fixture"
    assert float(run.metadata["tubing_length_m"]) == pytest.approx(40 * 0.3048)
    assert "/needle/imu" in run.topics and "/lines/pressure" in run.topics
    assert any(e["kind"] == "fault" for e in run.events)
    assert main(["runs", "show", res["run_id"], "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown["source"] == "simulation" and shown["simulated"] is True


def test_simulate_rejects_bad_arguments(env, capsys):
    assert main(["simulate", "--protocol", "nope"]) == 2  # usage (mrlab.cli.exits)
    assert main(["simulate", "--protocol", "chirp", "--tubing-ft", "40", "--tubing-m", "3"]) == 2
    assert "not both" in capsys.readouterr().err
    assert main(["simulate", "--protocol", "chirp", "--tubing-ft", "-3"]) == 4  # bad input
    assert "tubing_length_m" in capsys.readouterr().err
