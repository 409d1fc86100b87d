"""Live streaming to Rerun from the recorder thread: every recorded row reaches the
recording, as columns per topic (checked with Rerun's own `rerun rrd print`)."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from mrlab.session.models import SessionRequest

RERUN = Path(sys.executable).with_name("rerun")


def rrd_rows(path: Path) -> dict[str, int]:
    out = subprocess.run([str(RERUN), "rrd", "print", str(path)], capture_output=True, text=True, check=True).stdout
    rows: dict[str, int] = {}
    for n, entity, cols in re.findall(r"with (\d+) rows .*? - (/\S+) - data columns: \[(.*?)\]", out):
        if "Scalars:scalars" in cols:
            rows[entity] = rows.get(entity, 0) + int(n)
    return rows


@pytest.mark.skipif(not RERUN.exists() and shutil.which("rerun") is None, reason="rerun CLI not installed")
def test_session_streams_every_row_to_rerun(manager, tmp_path):
    import rerun as rr

    from mrlab.session.live import columns_sink

    from mrlab.session.recorder import COLUMNS

    rec = rr.RecordingStream("mrlab_session", recording_id="live-test")
    path = tmp_path / "live.rrd"
    rec.save(path)
    signals = tuple(c for c in COLUMNS if c.startswith(("slave_", "line", "ctrl_")))
    info = manager.start(SessionRequest(adapter="sim", duration_s=1.0), sinks=(columns_sink(rec, signals),))
    info = manager.wait(info.id, 10)
    rows = rrd_rows(path)
    assert rows["/slave/actuators"] == info.loop.cycles
    assert rows["/lines/pressure"] == info.loop.cycles
    assert rows["/controller/state"] == info.loop.cycles


def test_unreachable_viewer_is_an_event_not_a_failure(manager):
    # nothing listens on port 9: the SDK connects lazily, so the session must just run
    info = manager.start(SessionRequest(adapter="sim", duration_s=0.5, rerun_url="rerun+http://127.0.0.1:9/proxy"))
    info = manager.wait(info.id, 20)
    assert info.status == "stopped"
