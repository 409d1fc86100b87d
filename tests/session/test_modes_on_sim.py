"""A whole session of each mode on the simulator, read back from its MCAP file."""

from __future__ import annotations

import numpy as np
import pytest

from mrlab.protocols import get_protocol
from mrlab.session.messages import Collaborative, Command, ModeSpec, SessionRequest
from mrlab.store.mcap.reader import read_run
from mrlab.units import PSI_PA

from .conftest import run_to_end, sig, steady

# The simulated human master follows the operator's input within a few um (measured 3 um
# max on the staircase and sinusoids: encoder 1 um plus the master's own compliance).
HUMAN_TOL_M = 2e-5
# Ask for SCHED_FIFO where allowed (root, CAP_SYS_NICE): closed-loop physics tests then do
# not depend on the machine's load; refused, the session runs as usual (an event says so).
RT = 20


def proto_human(name: str, t_s: np.ndarray, axis: int, duration_s: float, lag: int = 0) -> np.ndarray:
    """The protocol's human column at the recorded cycle times (cycle k at t = k ms uses
    reference sample k; a skipped deadline skips samples, as time does; past the
    session's duration the reference holds its last sample). `lag` = 1 for what a sensor
    shows: a command written at cycle k acts during the next read."""
    n = int(round(duration_s * 1000.0))
    idx = np.clip(np.round(t_s * 1000.0).astype(int), 0, n - 1)
    idx = np.maximum(idx - lag, 0)
    return get_protocol(name).reference(1000.0).human[idx, axis]


def test_digital_session_ramps_to_an_operator_target(manager):
    info = manager.start(SessionRequest(adapter="sim", duration_s=1.5))
    manager.command(info.id, Command(q1_m=0.005, speed_m_s=0.02))
    info = manager.wait(info.id, 20)
    run = read_run(info.mcap_path)
    t, cmd = sig(run, "cmd_q1")
    _, motor = sig(run, "motor_q1")
    _, human = sig(run, "master_q1")
    assert info.status == "stopped" and info.stop_reason == "duration reached"
    assert len(t) == info.loop.cycles and len(t) >= 1000  # one row per cycle run
    # the slew limiter: never faster than the commanded 20 mm/s (a skipped deadline
    # moves the setpoint for the whole time elapsed, so compare with time, 1e-9 rounding)
    assert np.max(np.abs(np.diff(cmd)) / np.diff(t)) <= 0.02 * (1 + 1e-9)
    assert cmd[-1] == pytest.approx(0.005, abs=1e-12)  # 5 mm at 20 mm/s takes 0.25 s
    assert motor[-1] == pytest.approx(0.005, abs=2e-5)  # the motor servo reached it
    assert np.all(human == 0.0)  # digital: the human master does not move
    _, mode = sig(run, "ctrl_mode")
    assert np.all(mode == 1)
    assert manager.finished and manager.finished[0][0] == info.id
    assert manager.finished[0][2]["simulated"] == "true"


def test_manual_session_runs_the_staircase_on_the_human_master(manager):
    info, run = run_to_end(manager, SessionRequest(adapter="sim", protocol="staircase", duration_s=2.0))
    assert info.mode.mode == "manual"  # the staircase's own mode
    t, master = sig(run, "master_q1")
    ref = proto_human("staircase", t, 0, 2.0, lag=1)
    ok = steady(t)
    np.testing.assert_allclose(master[ok], ref[ok], atol=HUMAN_TOL_M)  # the simulated operator follows it
    _, cmd = sig(run, "cmd_q1")
    assert np.all(cmd == 0.0)  # manual: the motor master holds still
    _, slave = sig(run, "slave_q1")
    assert slave[-1] < -0.005  # the lead-in moved the slave toward -20 mm
    assert run.metadata["kind"] == "staircase" and run.metadata["protocol"] == "staircase"


def test_hybrid_session_drives_each_axis_from_its_source(manager):
    mode = ModeSpec(mode="hybrid", sources={"q1": "motor", "q2": "human", "z": "human"})
    info, run = run_to_end(manager, SessionRequest(adapter="sim", protocol="virtual_fixture", mode=mode, duration_s=3.0))
    t, cmd1 = sig(run, "cmd_q1")
    ref1 = proto_human("virtual_fixture", t, 0, 3.0)
    ref2 = proto_human("virtual_fixture", t, 1, 3.0, lag=1)
    assert np.max(np.abs(ref1)) > 1e-3  # the reference does move in 3 s
    # q1 from the motor master: its setpoint is the reference (velocity far below limits)
    np.testing.assert_allclose(cmd1, ref1, atol=1e-9)
    _, h1 = sig(run, "master_q1")
    assert np.all(h1 == 0.0)
    # q2 from the human master
    _, h2 = sig(run, "master_q2")
    ok = steady(t)
    np.testing.assert_allclose(h2[ok], ref2[ok], atol=HUMAN_TOL_M)
    _, cmd2 = sig(run, "cmd_q2")
    assert np.all(cmd2 == 0.0)
    _, mode_code = sig(run, "ctrl_mode")
    assert np.all(mode_code == 2)


def test_collaborative_assisted_penetration_superposes_the_oscillation(manager):
    mode = ModeSpec(mode="collaborative", collaborative=Collaborative(penetration_hz=10.0, penetration_amplitude_m=5e-4))
    # the protocol's own motor part off, to see the mode's oscillation alone (the
    # protocol's own run: test_penetration_protocol_runs_live_to_completion)
    info, run = run_to_end(manager, SessionRequest(adapter="sim", protocol="penetration", mode=mode, duration_s=2.0,
                                                   protocol_options={"osc_amplitude_m": 0.0}, realtime_priority=RT))
    t, cmd_z = sig(run, "cmd_z")
    # the protocol's own motor part is off (amplitude 0): all of cmd_z is our 10 Hz
    # power at the recorded (possibly uneven) times: peak at 10 Hz to the 0.1 Hz grid
    f = np.arange(1.0, 30.0, 0.1)
    power = np.abs(np.exp(-2j * np.pi * f[:, None] * t[None, :]) @ (cmd_z - cmd_z.mean()))
    assert f[np.argmax(power)] == pytest.approx(10.0, abs=0.11)
    assert np.max(np.abs(cmd_z)) == pytest.approx(5e-4, rel=0.01)
    _, human_z = sig(run, "master_z")
    ref = proto_human("penetration", t, 2, 2.0, lag=1)
    ok = steady(t)
    np.testing.assert_allclose(human_z[ok], ref[ok], atol=HUMAN_TOL_M)  # the human pushes at 45 mm/s
    assert human_z[-1] > 0.02


SERVO_SETTLE_S = 0.25  # the 4 Hz insertion servo's settling after a skipped deadline's jump
CALM_ROWS = 200  # 0.2 s: four periods of the 20 Hz assist to read its amplitude from


def calm_enough(t_s: np.ndarray) -> bool:
    """Whether the oscillation window (1.1-2.1 s) holds CALM_ROWS cycles away from stalls."""
    return np.count_nonzero((t_s > 1.1) & (t_s < 2.1) & steady(t_s, settle_s=SERVO_SETTLE_S)) >= CALM_ROWS


def test_penetration_protocol_runs_live_to_completion(manager):
    """C1 as the simulator runs it: the human master pushes 30 mm at 45 mm/s while the
    motor master superposes the protocol's 20 Hz, 6 mm reference, sent as it is (not
    cut by the gross-motion slew limiter); the 4 Hz insertion servo makes +-1.2 mm of it."""
    proto = get_protocol("penetration")
    request = SessionRequest(adapter="sim", protocol="penetration", realtime_priority=RT)
    info, run = run_to_end(manager, request)
    if not calm_enough(run.signal("cmd_z")[0]):
        # the loaded suite's stalls (two fresh-clone runs: 62 and 875 skipped cycles under
        # SCHED_FIFO, see 'session loop') left too little of the oscillation to judge the
        # servo by: once more, and that run is judged whatever its loop did
        info, run = run_to_end(manager, request)
    assert info.status == "stopped" and info.stop_reason in ("duration reached", "protocol complete"), info
    assert info.mode.mode == "collaborative" and info.duration_s == pytest.approx(proto.duration_s)
    t, cmd_z = sig(run, "cmd_z")
    assert t[-1] > proto.duration_s - 0.01  # ran to the end of the protocol
    idx = np.clip(np.round(t * 1000.0).astype(int), 0, int(proto.duration_s * 1000) - 1)
    motor_ref = proto.reference(1000.0).motor_m[:, 2]
    np.testing.assert_allclose(cmd_z, motor_ref[idx], atol=1e-12)  # the setpoint is the reference
    osc = (t > 1.1) & (t < 2.1)
    assert np.max(np.abs(cmd_z[osc])) == pytest.approx(0.006, rel=0.01)
    f = np.arange(5.0, 40.0, 0.25)
    power = np.abs(np.exp(-2j * np.pi * f[:, None] * t[osc][None, :]) @ (cmd_z[osc] - cmd_z[osc].mean()))
    assert f[np.argmax(power)] == pytest.approx(20.0, abs=0.26)
    _, motor_z = sig(run, "motor_z")
    # what the 4 Hz servo makes of it, away from a stalled machine's skipped deadlines (a
    # 63 ms stall in one fresh-clone run jumped the setpoint 1.2 mm: the servo overshot to 2.5)
    calm = osc & steady(t, settle_s=SERVO_SETTLE_S)
    assert np.count_nonzero(calm) >= CALM_ROWS, "the loop stalled all through the oscillation (see 'session loop')"
    assert 0.8e-3 < np.max(np.abs(motor_z[calm])) < 2.0e-3
    _, human_z = sig(run, "master_z")
    ok = steady(t)
    ref = proto_human("penetration", t, 2, proto.duration_s, lag=1)
    np.testing.assert_allclose(human_z[ok], ref[ok], atol=HUMAN_TOL_M)
    assert np.max(human_z) > 0.029  # the 30 mm push happened
    assert any(e["kind"] == "protocol" and "osc_hz=20" in e["text"] for e in run.events)
    assert run.metadata["kind"] == "penetration" and run.metadata["protocol"] == "penetration"


def fixture_run(manager, enabled: bool):
    mode = ModeSpec(mode="collaborative", collaborative=Collaborative(virtual_fixture=enabled))
    # twice the protocol's amplitude, half its lead-in: the obstacle is hit within 2 s
    return run_to_end(manager, SessionRequest(adapter="sim", protocol="virtual_fixture", mode=mode, duration_s=3.5,
                                              protocol_options={"amplitude_m": 0.012, "lead_s": 0.5},
                                              realtime_priority=RT))


def test_virtual_fixture_faults_on_pressure_and_regulates_zero_gauge(manager):
    info, run = fixture_run(manager, True)
    faults = [e for e in run.events if e["kind"] == "fault"]
    assert len(faults) == 1 and "sigma = 3.00 psi" in faults[0]["text"]
    t, loop = sig(run, "ctrl_pressure_loop")
    on = np.flatnonzero(loop == 7)
    assert on.size and np.all(loop[on[0]:] == 7)  # latched: every servo in the pressure loop
    _, p1 = sig(run, "line1")
    i0 = on[0]
    # it fired after the raw crossing, once the detector's 50 Hz low-pass crossed too:
    # within a few ms on this ramp (the filter's ~3 ms plus a cycle), never before it
    ic = int(np.flatnonzero(np.abs(p1) > 3 * PSI_PA)[0])
    assert abs(p1[i0]) > 3 * PSI_PA and 0 < t[i0] - t[ic] < 0.02, (t[ic], t[i0])
    _, fault = sig(run, "ctrl_fault")
    assert int(fault[-1]) & 0b111
    _, pset = sig(run, "cmd_line1")
    assert np.all(pset[i0:] == 0.0)
    # C2: the motor master then mirrors the human master (volumes cancel at 0 gauge)
    _, hum = sig(run, "master_q1")
    _, mot = sig(run, "motor_q1")
    late = slice(i0 + 300, None, 50)  # 50 ms steps: well above the 1 um encoder quantum
    r = np.corrcoef(np.diff(hum[late]), np.diff(mot[late]))[0, 1]
    assert r < -0.9, r
    # the line pressure comes back well below sigma once regulated
    assert np.median(np.abs(p1[i0 + 300:])) < 3 * PSI_PA


def test_without_the_fixture_the_same_run_crosses_sigma_and_nothing_switches(manager):
    info, run = fixture_run(manager, False)
    _, p1 = sig(run, "line1")
    assert np.max(np.abs(p1)) > 3 * PSI_PA  # the threshold is crossed...
    _, loop = sig(run, "ctrl_pressure_loop")
    assert np.all(loop == 0)  # ...but no servo leaves the position loop
    assert not [e for e in run.events if e["kind"] == "fault"]


def comp_run(manager, at_s):
    mode = ModeSpec(mode="collaborative", collaborative=Collaborative(
        angle_feedback_at_s=at_s, angle_gain_p=0.6, angle_gain_i_hz=1.5))  # fmt: skip
    return run_to_end(manager, SessionRequest(adapter="sim", protocol="angle_compensation", mode=mode, duration_s=3.0,
                                              realtime_priority=RT))


def angle_error_rms(run, ref: np.ndarray, after_s: float) -> float:
    t, th = sig(run, "imu_theta")
    _, ph = sig(run, "imu_phi")
    idx = np.round(t * 1000.0).astype(int)
    e = np.hypot(np.angle(np.exp(1j * (th - ref[idx, 0]))), ph - ref[idx, 1])[t >= after_s]
    return float(np.sqrt(np.mean(e**2)))


def test_angle_feedback_switches_on_at_its_time_and_reduces_the_error(manager):
    """Feedback on at 1 s: the switch happens on the first cycle at or after 1 s, the motor
    master is idle before and corrects after; with the same seed and the same simulated
    human, the error against the protocol's angle reference over 1.5-3 s is smaller than
    with feedback never on (measured ~0.02 rad closed against ~0.06 rad open; the bound
    0.7 leaves room for a noisy machine)."""
    ref = get_protocol("angle_compensation").reference(1000.0).angle_ref_rad
    info, run = comp_run(manager, 1.0)
    t, af = sig(run, "ctrl_angle_feedback")
    k_on = int(np.flatnonzero(af == 1)[0])
    assert k_on == int(np.flatnonzero(t >= 1.0)[0])
    _, cmd1 = sig(run, "cmd_q1")
    assert np.all(cmd1[:k_on] == 0.0)  # open loop: the motor master does nothing
    assert np.max(np.abs(cmd1[k_on:])) > 1e-5  # closed loop: it corrects
    assert any("angle feedback compensation on" in e["text"] for e in run.events)
    closed = angle_error_rms(run, ref, 1.5)
    _, run_open = comp_run(manager, None)
    open_ = angle_error_rms(run_open, ref, 1.5)
    assert closed < 0.7 * open_, (closed, open_)
