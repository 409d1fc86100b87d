"""`mrlab simulate`: the subcommand writes a run MCAP marked simulated."""

from __future__ import annotations

import argparse

import pytest

from mrlab.cli import simulate as cli_sim


def _parse(argv):
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="command", required=True)
    cli_sim.register(sub)
    return p.parse_args(argv)


def test_simulate_writes_a_readable_simulated_run(tmp_path):
    from mrlab.store.mcap.reader import read_run

    out = tmp_path / "vf.mcap"
    args = _parse(["simulate", "--protocol", "virtual_fixture", "--tubing-ft", "40", "--seed", "2", "--out", str(out)])
    assert args.func(args) == 0
    run = read_run(out)
    assert run.metadata["simulated"] == "true"
    assert run.metadata["protocol"] == "virtual_fixture" and run.metadata["kind"] == "virtual_fixture"
    assert float(run.metadata["tubing_length_m"]) == pytest.approx(40 * 0.3048)
    assert "/needle/imu" in run.topics and "/lines/pressure" in run.topics
    assert any(e["kind"] == "fault" for e in run.events)


def test_simulate_rejects_bad_arguments():
    with pytest.raises(SystemExit):
        _parse(["simulate", "--protocol", "nope"])
    args = _parse(["simulate", "--protocol", "chirp", "--tubing-ft", "40", "--tubing-m", "3"])
    with pytest.raises(ValueError, match="not both"):
        args.func(args)
    args = _parse(["simulate", "--protocol", "chirp", "--tubing-ft", "-3"])
    with pytest.raises(ValueError, match="tubing_length_m"):
        args.func(args)
