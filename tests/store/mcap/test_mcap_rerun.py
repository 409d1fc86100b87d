"""Run files open in Rerun's MCAP loader: `rerun mcap convert` decodes the protobuf
channels into typed entities, with every message and the written values."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mrlab.signals import TopicFrame
from mrlab.store.mcap.foxglove import log_bytes
from mrlab.store.mcap.writer import RunMcapWriter

RERUN = Path(sys.executable).with_name("rerun")
T0_NS = 1_700_000_000_000_000_000


@pytest.fixture
def rerun_cli(tmp_path: Path):
    exe = str(RERUN) if RERUN.exists() else shutil.which("rerun")
    if exe is None:
        pytest.skip("rerun CLI not installed")
    home = tmp_path / "home"
    home.mkdir()
    # a private HOME: the analytics banner and config never touch the user's
    env = {**os.environ, "HOME": str(home), "XDG_CONFIG_HOME": str(home / ".config"), "RERUN_LOG": "warn"}
    subprocess.run([exe, "analytics", "disable"], env=env, capture_output=True, check=True, timeout=60)

    def run(*args: str) -> str:
        proc = subprocess.run([exe, *args], env=env, capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr[-2000:]
        return proc.stdout

    return run


def test_rerun_decodes_protobuf_channels(tmp_path: Path, rerun_cli) -> None:
    n = 1500
    t = T0_NS + np.arange(n, dtype=np.int64) * 1_000_000
    path = tmp_path / "run.mcap"
    with open(path, "wb") as f:
        w = RunMcapWriter(f, chunk_size=1 << 14)
        w.write_frames({
            "/slave/actuators": TopicFrame(t, {"q1_m": np.full(n, 0.25), "q2_m": np.full(n, -0.5), "z_m": np.zeros(n)}),
            "/lines/pressure": TopicFrame(t[::3], {"line1_pa": np.full(n // 3, 1234.5), "line2_pa": np.zeros(n // 3), "line3_pa": np.zeros(n // 3)}),
        })
        w.write_message(w.register_topic("/events"), int(t[7]), log_bytes(int(t[7]), {"kind": "annotation", "text": "mark"}))
        w.finish()
    rrd = tmp_path / "run.rrd"
    rerun_cli("mcap", "convert", str(path), "-o", str(rrd))
    listing = rerun_cli("rrd", "print", str(rrd))
    rows: dict[tuple[str, str], int] = {}
    for m in re.finditer(r"with (\d+) rows .*? - (/\S+) - data columns: \[(\S+):message\]", listing):
        key = (m.group(2), m.group(3))
        rows[key] = rows.get(key, 0) + int(m.group(1))
    assert rows == {
        ("/slave/actuators", "mrlab.ActuatorState"): n,
        ("/lines/pressure", "mrlab.LinePressures"): n // 3,
    }
    # /events is foxglove.Log: Rerun's Foxglove decoder makes it a TextLog, not a raw struct
    assert re.search(r"with 1 rows .*? - /events - data columns: \[TextLog:level TextLog:text\]", listing)
    table = rerun_cli("rrd", "print", "-vvv", str(rrd))
    assert "{q1_m: 0.25, q2_m: -0.5, z_m: 0.0}" in table
    assert "{line1_pa: 1234.5, line2_pa: 0.0, line3_pa: 0.0}" in table
    assert "message_log_time" in table
