"""A session cut short (stop, e-stop, kill -9) claims only the protocol phases it ran;
its file spans exactly its samples; every stamp counts from the first sample's wall time;
an e-stop acts from the caller's thread, whatever the loop period."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from mrlab.devices.sim_adapter import SimAdapter
from mrlab.errors import InvalidRequest
from mrlab.protocols import get_protocol
from mrlab.session import manager as manager_mod
from mrlab.session.manager import SessionManager
from mrlab.session.messages import SessionRequest
from mrlab.session.ticker import Ticker
from mrlab.store.mcap.mcapfile import McapFile
from mrlab.store.mcap.reader import read_run

CHILD = Path(__file__).with_name("run_session_child.py")
PROTO = "insertion_force"  # 42 s; a phase marker at 1, 5, 9, ... s
MARKERS_S = [m.t_s for m in get_protocol(PROTO).reference(100.0).markers]


def file_span_ns(path) -> tuple[int, int]:
    with McapFile(path, require_summary=False) as mf:
        return mf.time_range()


def assert_claims_only_what_ran(path) -> None:
    run = read_run(path)
    t, _ = run.signal("cmd_z")
    first_ns, last_ns = run.t0_ns + int(round(t[0] * 1e9)), run.t0_ns + int(round(t[-1] * 1e9))
    assert t[0] == pytest.approx(0.0, abs=1e-9)  # the clock epoch is the first sample
    phases = [e for e in run.events if e.get("kind") == "protocol"]
    reached = [m for m in MARKERS_S if m <= t[-1]]
    assert len(phases) == len(reached) >= 1, (phases, t[-1])
    assert all(first_ns <= e["t_ns"] <= last_ns for e in run.events), [(e["kind"], e["t_ns"] - last_ns) for e in run.events]
    lo, hi = file_span_ns(path)
    assert (lo, hi) == (first_ns, last_ns)  # the run's duration is its samples'
    if "duration_s" in run.metadata:  # a finished file's loop figures (a recovered one has none)
        assert float(run.metadata["duration_s"]) == pytest.approx(t[-1] - t[0], abs=0.05)


def wait_elapsed(manager, sid, s: float, timeout_s: float = 20.0) -> None:
    deadline = time.monotonic() + timeout_s
    while manager.get(sid).elapsed_s < s:
        assert time.monotonic() < deadline
        time.sleep(0.02)


@pytest.mark.parametrize("how", ["stop", "estop"])
def test_a_protocol_cut_short_claims_only_the_phases_it_ran(manager, how):
    info = manager.start(SessionRequest(adapter="sim", protocol=PROTO, rate_hz=500))
    wait_elapsed(manager, info.id, 1.6)
    info = getattr(manager, how)(info.id)
    assert info.status == ("stopped" if how == "stop" else "estopped")
    assert_claims_only_what_ran(info.mcap_path)


def test_a_killed_protocol_session_recovers_only_the_phases_it_ran(tmp_path):
    runs = tmp_path / "runs"
    proc = subprocess.Popen([sys.executable, str(CHILD), str(runs), PROTO], stdout=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline().split()
        assert line and line[0] == "started", line
        time.sleep(2.0)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    (rec,) = SessionManager(runs).recover_orphans()
    assert_claims_only_what_ran(rec.mcap_path)


def test_stamps_count_from_the_first_samples_wall_time(manager, monkeypatch):
    """The loop starts late (here 0.3 s, as a loaded machine or a gc pass make it): the
    file's stamps must not be early by that delay."""
    first_read_ns: list[int] = []
    real_read = SimAdapter.read

    def read(self, now_s, dt_s):
        if not first_read_ns:
            first_read_ns.append(time.time_ns())
        return real_read(self, now_s, dt_s)

    monkeypatch.setattr(SimAdapter, "read", read)
    from mrlab.session.loop import Session

    real_rt = Session._realtime
    monkeypatch.setattr(Session, "_realtime", lambda self: (time.sleep(0.3), real_rt(self)))
    asked_ns = time.time_ns()
    info = manager.start(SessionRequest(adapter="sim", duration_s=0.5, rate_hz=500))
    info = manager.wait(info.id, 20)
    run = read_run(info.mcap_path)
    assert int(run.metadata["clock_epoch_ns"]) == run.t0_ns == info.started_at_ns
    assert run.t0_ns - asked_ns > 0.25e9  # the delay is not in the stamps...
    assert abs(run.t0_ns - first_read_ns[0]) < 5e6  # ...the first sample's wall time is (5 ms)
    assert all(e["t_ns"] >= run.t0_ns for e in run.events)


def test_ticker_wakes_at_once_when_asked():
    wake = threading.Event()
    tick = Ticker(0.5, wake=wake)  # a 2 s period
    tick.start()
    tick.wait()
    tick.done()
    threading.Timer(0.05, wake.set).start()
    t0 = time.perf_counter()
    tick.wait()
    assert tick.woken and time.perf_counter() - t0 < 0.2


def test_estop_acts_from_the_request_thread_not_the_next_period(manager, monkeypatch):
    """At 1 Hz (a period far longer than any reply may take; the service refuses such a
    rate, the engine must still not wait for it): the adapter is commanded to stop before
    `estop` returns, the reply says 'estopped', and the file is finished at once."""
    monkeypatch.setattr(manager_mod, "check_rate", lambda adapter, rate_hz: None)
    info = manager.start(SessionRequest(adapter="sim", duration_s=60.0, rate_hz=1.0))
    time.sleep(1.3)  # inside the second period
    session = manager._sessions[info.id]
    assert session.status == "running" and not session.adapter._estopped
    t0 = time.monotonic()
    got = manager.estop(info.id, wait_s=None)
    assert got.status == "estopped" and session.adapter._estopped  # commanded from this thread
    assert time.monotonic() - t0 < 0.1
    got = manager.wait(info.id, 5.0)
    assert got.status == "estopped" and time.monotonic() - t0 < 1.0  # not at the next deadline (~0.7 s on)
    run = read_run(got.mcap_path)
    estops = [e for e in run.events if e["kind"] == "estop"]
    assert len(estops) == 1 and estops[0]["t_ns"] <= file_span_ns(got.mcap_path)[1]


def test_stop_ends_a_slow_loop_at_once(manager, monkeypatch):
    monkeypatch.setattr(manager_mod, "check_rate", lambda adapter, rate_hz: None)
    info = manager.start(SessionRequest(adapter="sim", duration_s=60.0, rate_hz=1.0))
    time.sleep(1.3)
    t0 = time.monotonic()
    got = manager.stop(info.id, wait_s=5.0)
    assert got.status == "stopped" and time.monotonic() - t0 < 1.0


@pytest.mark.parametrize("rate_hz", [1.0, 50.0, 99.9])
def test_rate_outside_the_adapters_range_is_refused_naming_the_field(manager, rate_hz):
    with pytest.raises(InvalidRequest) as err:
        manager.start(SessionRequest(adapter="sim", duration_s=1.0, rate_hz=rate_hz))
    assert err.value.context["field"] == "rate_hz" and "100" in err.value.detail
    assert manager.list() == []


def test_the_watchdog_is_on_by_default(tmp_path):
    m = SessionManager(tmp_path / "runs")  # the default: a 2 s heartbeat timeout
    try:
        info = m.start(SessionRequest(adapter="sim", duration_s=20.0, rate_hz=500))
        assert info.heartbeat_timeout_s == 2.0
        deadline = time.monotonic() + 10
        while m.get(info.id).status != "holding":
            assert time.monotonic() < deadline, m.get(info.id)
            time.sleep(0.05)
        assert 2.0 <= m.get(info.id).elapsed_s < 3.5
        m.heartbeat(info.id)
        deadline = time.monotonic() + 5
        while m.get(info.id).status != "running":
            assert time.monotonic() < deadline
            time.sleep(0.02)
        m.stop(info.id)
        off = m.start(SessionRequest(adapter="sim", duration_s=20.0, rate_hz=500, heartbeat_timeout_s=0))
        assert off.heartbeat_timeout_s is None
        wait_elapsed(m, off.id, 2.6)
        assert m.get(off.id).status == "running"  # turned off for this session
        m.stop(off.id)
    finally:
        m.shutdown()


def test_settings_set_the_services_default_watchdog(tmp_path):
    from mrlab.services import Services
    from mrlab.settings import Settings

    svc = Services(Settings(data_dir=tmp_path / "d", session_heartbeat_timeout_s=0.7))
    try:
        assert svc.sessions.heartbeat_timeout_s == 0.7
    finally:
        svc.shutdown()
    svc = Services(Settings(data_dir=tmp_path / "e", session_heartbeat_timeout_s=0))
    try:
        assert svc.sessions.heartbeat_timeout_s is None
    finally:
        svc.shutdown()
