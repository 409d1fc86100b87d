"""Helpers: a SessionManager on a temporary data folder, and reading a finished run back."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import numpy as np
import pytest

from mrlab.session.manager import SessionManager
from mrlab.store.mcap.reader import read_run


class Finished(list):
    def __call__(self, sid, path, meta):
        self.append((sid, Path(path), meta))


@pytest.fixture
def manager(tmp_path):
    done = Finished()
    m = SessionManager(tmp_path / "runs", on_finished=done, heartbeat_timeout_s=None)  # no operator in these tests
    m.finished = done
    m.runs_seen = []  # (info, events) of every run_to_end: shown when a test fails
    yield m
    m.shutdown()


def run_to_end(manager, request, timeout_s: float = 30.0):
    """Start, wait for the end, return (info, RunSignals of the file)."""
    others = sorted(t.name for t in threading.enumerate())  # who else may hold the interpreter lock
    info = manager.start(request)
    info = manager.wait(info.id, timeout_s)
    assert info.status in ("stopped", "estopped", "failed"), info
    run = read_run(info.mcap_path)
    if hasattr(manager, "runs_seen"):
        manager.runs_seen.append((info, run.events, others))
    return info, run


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """A failed session test says how its loop ran (lateness, overruns, skipped deadlines,
    the realtime events) and the machine's load: a closed-loop figure that misses under
    load is then told apart from one that is wrong."""
    outcome = yield
    report = outcome.get_result()
    manager = item.funcargs.get("manager") if hasattr(item, "funcargs") else None
    if report.when != "call" or not report.failed or not getattr(manager, "runs_seen", None):
        return
    lines = [f"load average {os.getloadavg()}"]
    for info, events, others in manager.runs_seen:
        lines.append(f"{info.id}: {info.status} ({info.stop_reason}), loop {info.loop}")
        lines.append(f"  threads of this process before it started: {len(others)}: {', '.join(others)}")
        lines += [f"  event {e.get('kind')}: {e.get('text')}" for e in events if e.get("kind") != "protocol"]
    report.sections.append(("session loop", "\n".join(lines)))


def sig(run, name: str) -> tuple[np.ndarray, np.ndarray]:
    return run.signal(name)


def steady(t_s: np.ndarray, settle_s: float = 0.05, period_s: float = 1e-3) -> np.ndarray:
    """Rows not within `settle_s` after a skipped deadline (a stalled machine makes the
    simulated human's input jump; its master then needs a few ms to catch up)."""
    gap = np.r_[False, np.diff(t_s) > 1.5 * period_s]
    last_gap = np.maximum.accumulate(np.where(gap, np.arange(t_s.size), -10**9))
    return (t_s - np.where(last_gap >= 0, t_s[np.maximum(last_gap, 0)], -np.inf)) > settle_s
