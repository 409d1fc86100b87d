"""kill -9 of a process running a session, then start-up recovery of its file."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from mrlab.session.manager import SessionManager
from mrlab.store.mcap.reader import read_run
from mrlab.store.mcap.recover import check

CHILD = Path(__file__).with_name("run_session_child.py")


def test_killed_session_is_recovered_up_to_the_last_flush(tmp_path):
    runs = tmp_path / "runs"
    proc = subprocess.Popen([sys.executable, str(CHILD), str(runs)], stdout=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline().split()
        assert line and line[0] == "started", line
        sid = line[1]
        time.sleep(2.0)
        killed_at_ns = time.time_ns()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    partial = runs / "sessions" / f"{sid}.mcap.partial"
    assert partial.exists() and not (runs / "sessions" / f"{sid}.mcap").exists()

    recovered = SessionManager(runs).recover_orphans()
    assert [r.session_id for r in recovered] == [sid]
    rec = recovered[0]
    assert not partial.exists() and rec.mcap_path.exists()
    check(rec.mcap_path)  # a complete, indexed file
    assert rec.metadata["recovered"] == "true" and rec.metadata["operator"] == "kill-test"
    run = read_run(rec.mcap_path)
    t, q1 = run.signal("cmd_q1")
    assert run.metadata["simulated"] == "true"
    # flushed every 0.5 s: what was lost is at most the last second before the kill
    t_last_ns = int(run.t0_ns + t[-1] * 1e9)
    assert killed_at_ns - t_last_ns < 1.0e9, (killed_at_ns - t_last_ns) / 1e9
    assert t[-1] > 1.0  # ~2.2 s ran; at least a second is there
    assert np.all(np.diff(t) > 0)
    assert q1[-1] > 0.0  # the commanded ramp is in the file
    # a second scan finds nothing more
    assert SessionManager(runs).recover_orphans() == []


def test_a_running_session_is_never_taken_for_an_orphan(tmp_path):
    """Its recorder holds a lock on the partial file: a second manager on the same folder
    (another process in practice: test_session_cli.py) leaves it alone."""
    from mrlab.session.messages import SessionRequest

    runs = tmp_path / "runs"
    a = SessionManager(runs)
    info = a.start(SessionRequest(adapter="sim", duration_s=1.0))
    try:
        time.sleep(0.3)
        partial = runs / "sessions" / f"{info.id}.mcap.partial"
        assert partial.exists()
        assert SessionManager(runs).recover_orphans() == []
        assert partial.exists()
    finally:
        info = a.wait(info.id, 20)
    assert info.status == "stopped" and Path(info.mcap_path).exists()
