"""`mrlab replay RUN --rrd OUT` on a simulated, validated run: the recording holds the
run's signals and its verdicts; an unknown run is a one-line error, exit 2."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from mrlab.replay import entities as E
from tests.replay.replay_helpers import rrd_rows


def _mrlab(env, *args):
    return subprocess.run([sys.executable, "-m", "mrlab.cli.main", *args], env=env, capture_output=True, text=True,
                          timeout=300)


def test_replay_writes_the_runs_recording_with_its_verdicts(tmp_path):
    env = dict(os.environ, MRLAB_DATA_DIR=str(tmp_path / "data"), RERUN_ANALYTICS="0")
    sim = _mrlab(env, "simulate", "--protocol", "virtual_fixture", "--rate-hz", "500", "--json")
    assert sim.returncode == 0, sim.stderr
    run_id = json.loads(sim.stdout)["run_id"]
    out = tmp_path / "run.rrd"
    r = _mrlab(env, "replay", run_id, "--rrd", str(out))
    assert r.returncode == 0, r.stderr
    temporal, _ = rrd_rows(out)
    assert temporal[f"/{E.PRESSURE}"] > 100
    assert temporal[f"/{E.VERDICT_LOG}"] >= 5
    bad = _mrlab(env, "replay", "run_nope", "--rrd", str(tmp_path / "x.rrd"))
    assert bad.returncode == 3 and bad.stderr.startswith("mrlab: run 'run_nope' is not in the data folder")
    assert "Traceback" not in bad.stderr
