"""One supervisor: the offline simulator (`mrlab.sim.simulate`) and a live session on the
simulator adapter (the real SessionManager and session loop, its clock replaced by one
that never sleeps) give the same command sequence, cycle for cycle, on the same protocol,
for C2 (fault fixture) and C3 (angle compensation)."""

from __future__ import annotations

import numpy as np
import pytest

from mrlab.protocols import get_protocol
from mrlab.session import loop as session_loop
from mrlab.session.manager import SessionManager
from mrlab.session.messages import SessionRequest
from mrlab.session.ticker import Ticker
from mrlab.sim import simulate
from mrlab.store.mcap.reader import read_run

COMMANDS = ("cmd_q1", "cmd_q2", "cmd_z", "cmd_line1", "cmd_line2", "cmd_line3",
            "ctrl_fault", "ctrl_pressure_loop", "ctrl_angle_feedback")  # fmt: skip


class SimulatedClock(Ticker):
    """The session loop's ticker in simulated time: deadline k at k periods, reached at once
    (no sleep, no skipped deadline), pausing now and then so the recorder keeps up."""

    def wait(self) -> tuple[int, int]:
        if self._k and self._k % 500 == 0:
            self.wake.wait(0.002) if self.wake is not None else None
        self._start = self._t0
        return self._k, self._k * self.period_ns

    def done(self) -> None:
        self.cycles += 1
        self._k += 1


@pytest.fixture
def manager(tmp_path, monkeypatch):
    monkeypatch.setattr(session_loop, "Ticker", SimulatedClock)
    m = SessionManager(tmp_path / "runs", flush_s=0.05, heartbeat_timeout_s=None)
    yield m
    m.shutdown()


CASES = {
    "C2": ("virtual_fixture", {"duration_s": 3.0}),
    "C3": ("angle_compensation", {"duration_s": 3.0, "feedback_on_s": 1.0}),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_offline_runner_and_live_session_command_the_same(manager, case):
    name, opts = CASES[case]
    info = manager.start(SessionRequest(adapter="sim", protocol=name, protocol_options=opts,
                                        tubing_length_m=get_protocol(name).line_length_m, seed=3))  # fmt: skip
    info = manager.wait(info.id, 120)
    assert info.status == "stopped" and info.loop.skipped == 0, info
    live = read_run(info.mcap_path)
    off = simulate(get_protocol(name).with_params(**opts), seed=3)
    n = int(round(opts["duration_s"] * 1000))
    for col in COMMANDS:
        _, a = live.signal(col)
        _, b = off.signal(col)
        assert a.shape == b.shape == (n,), col
        np.testing.assert_array_equal(a, b, err_msg=col)
    if case == "C2":
        _, loop = off.signal("ctrl_pressure_loop")
        assert loop[-1] == 7  # the fault did fire inside the 3 s
    else:
        _, cmd = off.signal("cmd_q1")
        assert np.ptp(cmd[1100:]) > 0  # the compensation did move the motor master
    # the measured signals are the same physics too
    _, a = live.signal("slave_q1")
    _, b = off.signal("slave_q1")
    np.testing.assert_array_equal(a, b)
