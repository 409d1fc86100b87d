"""Live streaming to Rerun off the loop: every recorded row reaches the recording in the
replay dashboard's entity layout (checked with Rerun's own `rerun rrd print`)."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from mrlab.session.messages import SessionRequest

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
    from mrlab.session.live import rerun_sink
    from mrlab.session.recorder import COLUMNS

    path = tmp_path / "live.rrd"
    # what `rerun_url` starts, saving to a file instead of a viewer: a process of its own
    sink = rerun_sink(None, "live-test", COLUMNS, kind="free", save_path=str(path))
    info = manager.start(SessionRequest(adapter="sim", duration_s=1.0), sinks=(sink,))
    info = manager.wait(info.id, 20)
    rows = rrd_rows(path)
    # the replay dashboard's entities (mrlab.replay.entities), one row per recorded cycle
    def under(prefix: str) -> int:
        return max((n for e, n in rows.items() if e.startswith(prefix)), default=0)

    assert under("/position/q1") == info.loop.cycles
    assert under("/position/z") == info.loop.cycles
    assert under("/pressure") == info.loop.cycles
    assert sink.dropped == 0


def test_unreachable_viewer_is_an_event_not_a_failure(manager):
    # nothing listens on port 9: the SDK connects lazily, so the session must just run
    info = manager.start(SessionRequest(adapter="sim", duration_s=0.5, rerun_url="rerun+http://127.0.0.1:9/proxy"))
    info = manager.wait(info.id, 20)
    assert info.status == "stopped"


def test_a_process_whose_viewer_never_answered_still_exits(tmp_path):
    """The stream process is terminated with blocks still queued for it; the queue's
    feeder thread must not keep the interpreter from exiting (it did: pytest hung)."""
    child = Path(__file__).with_name("live_exit_child.py")
    out = subprocess.run([sys.executable, str(child), str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.split() == ["stopped"], out.stderr
