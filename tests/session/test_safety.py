"""Limits refuse commands with a reason (and log them); the watchdog holds then stops;
the e-stop ends a session; protocols beyond the limits never start."""

from __future__ import annotations

import time

import numpy as np
import pytest

from mrlab.devices import safety
from mrlab.errors import CommandRefused, Conflict, NotFound
from mrlab.session.messages import Command, SessionRequest
from mrlab.store.mcap.reader import read_run
from mrlab.units import PSI_PA

from .conftest import sig

LIM = safety.Limits()


@pytest.mark.parametrize(
    "axis, pos, speed, limit",
    [(0, 0.051, None, "stroke"), (2, -0.046, None, "stroke"), (1, 0.01, 0.061, "velocity"), (0, float("nan"), None, "stroke")],
)
def test_check_target_refuses_beyond_each_limit(axis, pos, speed, limit):
    with pytest.raises(CommandRefused) as info:
        safety.check_target(LIM, axis, pos, speed)
    assert info.value.context["limit"] == limit


def test_check_target_accepts_the_edges():
    safety.check_target(LIM, 0, 0.050, 0.060)  # exactly at the limits is allowed
    safety.check_target(LIM, 2, -0.045, 0.150)
    safety.check_pressure(LIM, 1, -30 * PSI_PA)
    with pytest.raises(CommandRefused, match="psi"):
        safety.check_pressure(LIM, 3, 30.01 * PSI_PA)


def test_slew_limiter_never_exceeds_the_speed_and_clamps_the_stroke():
    sl = safety.SlewLimiter(LIM)
    sl.speed[0] = 0.01
    xs = [sl.step(0, 1.0, 1e-3) for _ in range(6000)]  # a target far beyond the stroke
    assert np.max(np.diff(np.r_[0.0, xs])) == pytest.approx(1e-5, rel=1e-9)
    assert xs[-1] == 0.050  # stopped at the stroke limit
    assert xs[4999] == pytest.approx(0.050) and xs[4998] < 0.050  # 50 mm at 10 mm/s = 5 s


def test_check_trajectory_refuses_a_sustained_ramp_but_not_a_step():
    t = np.arange(0, 1, 1e-3)
    step = np.where(t < 0.5, 0.0, 0.01)  # a step: executed by the slew limiter
    safety.check_trajectory(LIM, 0, t, step)
    with pytest.raises(CommandRefused, match="velocity"):
        safety.check_trajectory(LIM, 0, t, 0.07 * t * (t < 0.5))  # 70 mm/s ramp
    with pytest.raises(CommandRefused, match="stroke"):
        safety.check_trajectory(LIM, 0, t, 0.06 * t)


def test_watchdog_states():
    wd = safety.Watchdog(safety.WatchdogPolicy(timeout_s=0.2, action="hold", stop_after_s=1.0))
    assert wd.check(0.19) == "ok"
    assert wd.check(0.21) == "hold"
    wd.beat(0.3)
    assert wd.check(0.4) == "ok"
    assert wd.check(1.31) == "stop"
    wd.beat(1.4)
    assert wd.check(1.41) == "stop"  # a stop is final
    assert safety.Watchdog(safety.WatchdogPolicy(timeout_s=0.2, action="stop")).check(0.25) == "stop"
    assert safety.Watchdog(safety.WatchdogPolicy()).check(1e9) == "ok"  # no watchdog
    with pytest.raises(ValueError, match="action"):
        safety.WatchdogPolicy(timeout_s=1.0, action="pause")


def test_session_refuses_commands_with_a_reason_and_logs_them(manager):
    info = manager.start(SessionRequest(adapter="sim", duration_s=1.0))
    with pytest.raises(CommandRefused, match="stroke limit"):
        manager.command(info.id, Command(q1_m=0.2))
    with pytest.raises(CommandRefused, match="velocity limit"):
        manager.command(info.id, Command(q2_m=0.001, speed_m_s=0.5))
    with pytest.raises(CommandRefused, match="psi"):
        manager.command(info.id, Command(line3_pa=1e6))
    manager.command(info.id, Command(q1_m=0.002, speed_m_s=0.01))  # a good one still goes
    info = manager.wait(info.id, 20)
    run = read_run(info.mcap_path)
    refused = [e for e in run.events if e["kind"] == "refused"]
    assert len(refused) == 3 and "stroke" in refused[0]["text"]
    _, cmd = sig(run, "cmd_q1")
    assert cmd[-1] == pytest.approx(0.002)
    _, fault = sig(run, "ctrl_fault")
    assert int(fault[-1]) & safety.FAULT_LIMIT


def test_protocol_beyond_the_limits_never_starts(tmp_path):
    from mrlab.session.manager import SessionManager

    tight = SessionManager(tmp_path, limits=safety.Limits(stroke_m=(0.010, 0.010, 0.010)))
    with pytest.raises(CommandRefused, match="q1 reference reaches -20.00 mm"):
        tight.start(SessionRequest(adapter="sim", protocol="staircase"))
    assert tight.list() == []
    # C1 with a 30 mm oscillation at 20 Hz: even through the 4 Hz insertion servo the
    # motor master would move at ~740 mm/s: refused (the protocol's own 6 mm starts)
    with pytest.raises(CommandRefused, match="superposed reference would move the motor master at"):
        SessionManager(tmp_path).start(SessionRequest(adapter="sim", protocol="penetration",
                                                      protocol_options={"osc_amplitude_m": 0.03}))


def c1_reference(amplitude_m=0.006, hz=20.0):
    from mrlab.protocols import get_protocol

    r = get_protocol("penetration").with_params(osc_amplitude_m=amplitude_m, osc_hz=(hz,)).reference(1000.0)
    return r.t_s, r.motor_m[:, 2]


def test_superposed_motion_is_checked_through_the_servo_not_at_the_reference_speed():
    t, z = c1_reference()
    assert np.max(np.abs(np.diff(z) / np.diff(t))) > 0.7  # the 6 mm, 20 Hz reference: ~750 mm/s
    with pytest.raises(CommandRefused, match="z reference moves at"):
        safety.check_trajectory(LIM, 2, t, z)  # as gross motion it is far beyond 150 mm/s
    # through N2's 4 Hz insertion servo the motor master moves at ~150 mm/s (the simulator
    # measures 148 mm/s, +-1.3 mm): within the 300 mm/s superposed-motion limit
    v, _ = safety.servo_motion_speed(4.0, t, z)
    assert 0.14 < v < 0.16
    safety.check_superposed(LIM, 2, t, z)
    # the same series on an angulation axis (no servo credit) is gross motion: refused
    with pytest.raises(CommandRefused, match="q1 reference moves at"):
        safety.check_superposed(LIM, 0, t, z)
    # a slow superposed ramp is not attenuated by the servo: 400 mm/s over 25 mm is refused
    tt = np.arange(0, 0.2, 1e-3)
    with pytest.raises(CommandRefused, match="superposed"):
        safety.check_superposed(LIM, 2, tt, np.minimum(0.4 * tt, 0.025))
    with pytest.raises(CommandRefused, match="stroke"):
        safety.check_superposed(LIM, 2, tt, np.full_like(tt, 0.046))


def test_servo_motion_speed_is_the_single_pole_response():
    t = np.arange(0, 1, 1e-4)
    v, k = safety.servo_motion_speed(4.0, t, np.where(t < 0.5, 0.0, 1e-3))
    assert v == pytest.approx(2 * np.pi * 4.0 * 1e-3, rel=1e-12) and t[k] == pytest.approx(0.5)  # a 1 mm step
    # a sine through a single pole: amplitude * w / hypot(1, f / fb) once steady, a little
    # more in the start-up transient (from rest)
    x = 1e-3 * np.sin(2 * np.pi * 10 * t)
    steady = 1e-3 * 2 * np.pi * 10 / np.hypot(1, 10 / 4)
    v, _ = safety.servo_motion_speed(4.0, t, x)
    assert steady < v < 1.1 * steady


def test_oscillation_limits():
    safety.check_oscillation(LIM, 2, 5e-3, 20.0)  # the largest C1 ModeSpec allows: ~126 mm/s of motion
    safety.check_oscillation(LIM, 2, 5e-3, 50.0, superposed_peak_m=6e-3)  # with C1's 6 mm: a step of 11 mm
    with pytest.raises(CommandRefused, match="oscillation"):
        safety.check_oscillation(LIM, 2, 5e-3, 20.0, superposed_peak_m=8e-3)
    with pytest.raises(CommandRefused, match="its velocity"):
        safety.check_oscillation(LIM, 0, 1e-3, 20.0)  # no servo credit on q1: 126 mm/s > 60


def test_an_oscillation_beyond_the_limit_is_refused_at_start_and_as_a_mode(tmp_path):
    from mrlab.session.manager import SessionManager
    from mrlab.session.messages import Collaborative, ModeSpec

    slow = safety.Limits(superposed_velocity_m_s=(0.06, 0.06, 0.1))
    m = SessionManager(tmp_path, limits=slow)
    c1 = ModeSpec(mode="collaborative", collaborative=Collaborative(penetration_hz=20.0, penetration_amplitude_m=5e-3))
    with pytest.raises(CommandRefused, match="z oscillation 5.00 mm at 20 Hz"):
        m.start(SessionRequest(adapter="sim", mode=c1, duration_s=1.0))
    info = m.start(SessionRequest(adapter="sim", duration_s=1.0))
    with pytest.raises(CommandRefused, match="oscillation"):
        m.set_mode(info.id, c1)
    info = m.wait(info.id, 20)
    run = read_run(info.mcap_path)
    assert [e["text"] for e in run.events if e["kind"] == "refused"][0].startswith("mode refused: z oscillation")
    _, mode = sig(run, "ctrl_mode")
    assert np.all(mode == 1)  # still digital


def test_watchdog_holds_refuses_then_resumes_then_stops(manager):
    req = SessionRequest(adapter="sim", duration_s=10.0, heartbeat_timeout_s=0.2, watchdog_stop_after_s=0.8)
    info = manager.start(req)
    manager.command(info.id, Command(q1_m=0.004, speed_m_s=0.004))  # a 1 s ramp
    for _ in range(4):
        time.sleep(0.1)
        manager.heartbeat(info.id)
    time.sleep(0.45)  # heartbeat late: hold
    assert manager.get(info.id).status == "holding"
    with pytest.raises(CommandRefused, match="heartbeat"):
        manager.command(info.id, Command(q1_m=0.0))
    manager.heartbeat(info.id)
    time.sleep(0.05)
    assert manager.get(info.id).status == "running"
    info = manager.wait(info.id, 5)  # no more heartbeats: stop after 0.8 s
    assert info.status == "stopped" and info.stop_reason.startswith("watchdog")
    assert info.elapsed_s < 3.0
    run = read_run(info.mcap_path)
    t, fault = sig(run, "ctrl_fault")
    _, cmd = sig(run, "cmd_q1")
    held = (fault.astype(int) & safety.FAULT_WATCHDOG) > 0
    first_hold = np.flatnonzero(held)[0]
    hold_end = first_hold + np.flatnonzero(~held[first_hold:])[0]
    assert np.all(cmd[first_hold:hold_end] == cmd[first_hold])  # the setpoint froze
    assert cmd[first_hold] < 0.004  # mid-ramp
    texts = [e["text"].split(":")[0] for e in run.events if e["kind"] == "watchdog"]
    assert [x.split(" ")[0] for x in texts] == ["heartbeat", "heartbeat", "heartbeat", "watchdog"]
    assert "holding" in [e["text"] for e in run.events if e["kind"] == "watchdog"][2]  # hold, resume, hold, stop


def test_estop_ends_the_session_and_the_motors_hold(manager):
    info = manager.start(SessionRequest(adapter="sim", duration_s=10.0))
    manager.command(info.id, Command(q1_m=0.01, speed_m_s=0.02))
    time.sleep(0.3)
    info = manager.estop(info.id)
    assert info.status == "estopped" and info.fault & safety.FAULT_ESTOP
    run = read_run(info.mcap_path)
    assert any(e["kind"] == "estop" for e in run.events)
    with pytest.raises(Conflict):
        manager.command(info.id, Command(q1_m=0.0))
    with pytest.raises(Conflict):
        manager.stop(info.id)
    with pytest.raises(NotFound):
        manager.get("nope")
    assert manager.finished[-1][2]["status"] == "estopped"


def test_one_session_at_a_time(manager):
    info = manager.start(SessionRequest(adapter="sim", duration_s=5.0))
    with pytest.raises(Conflict, match="running"):
        manager.start(SessionRequest(adapter="sim", duration_s=1.0))
    manager.stop(info.id)
    assert manager.get(info.id).stop_reason == "stopped by request"
