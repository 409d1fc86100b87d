"""The simulated operator following a displayed reference (C3, `mrlab.sim.operator`):
delay, gain and drift as stated, independent of the cycle length, refusing bad input; and
on the simulator adapter the operator's hand holds the angulation handles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mrlab.devices.port import DeviceCommand
from mrlab.devices.sim_adapter import SimAdapter, operator_follows
from mrlab.protocols import get_protocol
from mrlab.sim.operator import DRIFT_RAMP_S, ReferenceFollower, Tracking
from mrlab.sim.parameters import load_parameters


def follow(tr: Tracking, t: np.ndarray, x: np.ndarray, seed: int = 0) -> np.ndarray:
    f = ReferenceFollower(tr, seed)
    return np.array([f.step(float(tk), (float(v), -float(v), 0.5))[:2] for tk, v in zip(t, x)])


def test_delay_and_gain_are_exact_on_any_cycle_length():
    tr = Tracking(delay_s=0.2, gain=0.9, drift_m=0.0, drift_hz=0.01)
    ramp = lambda t: 0.01 * np.sin(0.7 * t) + 0.002 * t  # noqa: E731
    for dt in (1e-3, 2.5e-3, 7e-3):
        t = np.arange(1, int(3.0 / dt)) * dt
        y = follow(tr, t, ramp(t))
        late = t > 0.2 + dt
        # linear interpolation between cycles: exact to the path's curvature x dt^2
        np.testing.assert_allclose(y[late, 0], 0.9 * ramp(t[late] - 0.2), atol=2e-8 + 0.01 * 0.49 * dt**2)
        np.testing.assert_allclose(y[late, 1], -0.9 * ramp(t[late] - 0.2), atol=2e-8 + 0.01 * 0.49 * dt**2)
        early = t < 0.2
        np.testing.assert_allclose(y[early, 0], 0.9 * ramp(t[0]))  # before the delay: where the operator started


def test_irregular_cycles_give_the_same_path():
    tr = Tracking(delay_s=0.15, gain=1.0, drift_m=0.0, drift_hz=0.01)
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.5e-3, 3e-3, 2000))
    y = follow(tr, t, np.cos(t))
    late = t > 0.2
    np.testing.assert_allclose(y[late, 0], np.cos(t[late] - 0.15), atol=2e-6)


def test_drift_is_common_mode_bounded_grows_in_and_its_phase_follows_the_seed():
    tr = Tracking(delay_s=0.0, gain=1.0, drift_m=1e-3, drift_hz=0.05)
    t = np.arange(1, 60001) * 1e-3
    a = follow(tr, t, np.zeros_like(t), seed=1)
    b = follow(tr, t, np.zeros_like(t), seed=2)
    assert np.allclose(a[:, 0], a[:, 1])  # the same on both handles
    assert np.max(np.abs(a)) <= 1e-3 + 1e-12 and np.max(np.abs(a)) > 0.9e-3
    assert abs(a[0, 0]) < 1e-6  # starts on the reference
    ramp_end = int(DRIFT_RAMP_S / 1e-3)
    assert np.all(np.abs(a[:ramp_end, 0]) <= 1e-3 * t[:ramp_end] / DRIFT_RAMP_S + 1e-12)
    assert not np.allclose(a, b)  # another run, another phase
    np.testing.assert_array_equal(a, follow(tr, t, np.zeros_like(t), seed=1))  # reproducible


def test_the_gain_error_shortens_excursions_about_the_centre_not_the_pose():
    """A path about a held pose (C3's `pose_q1_m`, `pose_q2_m`): the operator lands on the
    pose and undershoots the excursions from it; the default centre is mid-stroke."""
    tr = Tracking(delay_s=0.0, gain=0.9, drift_m=0.0, drift_hz=0.01)
    f = ReferenceFollower(tr, centre_m=(0.03, -0.02))
    assert f.step(0.001, (0.03, -0.02, 0.0))[:2] == pytest.approx((0.03, -0.02), abs=1e-15)
    assert f.step(0.002, (0.04, -0.03, 0.0))[:2] == pytest.approx((0.03 + 0.9 * 0.01, -0.02 - 0.9 * 0.01), abs=1e-15)
    assert ReferenceFollower(tr).step(0.001, (0.04, 0.0, 0.0))[0] == pytest.approx(0.9 * 0.04)
    with pytest.raises(ValueError, match="centre_m"):
        ReferenceFollower(tr, centre_m=(math.nan, 0.0))


def test_the_centre_is_reached_with_the_paths_lead_in():
    """The operator starts at rest where the path does (mid-stroke): with the centre
    reached over the lead-in, the first set-point is the intended one (without it a 35 mm
    pose made a 5 % x 35 mm = 1.75 mm step at t = 0, a 140 psi spike on the lines); after the
    lead-in the undershoot acts about the full pose."""
    tr = Tracking(delay_s=0.0, gain=0.95, drift_m=0.0, drift_hz=0.01)
    f = ReferenceFollower(tr, centre_m=(0.035, 0.035), centre_lead_s=3.0)
    assert f.step(0.0, (0.0, 0.0, 0.0))[:2] == pytest.approx((0.0, 0.0), abs=1e-15)
    assert f.step(1.5, (0.0175, 0.0175, 0.0))[0] == pytest.approx(0.0175, abs=1e-12)  # on the ramp: no undershoot
    assert f.step(4.0, (0.045, 0.035, 0.0))[:2] == pytest.approx((0.035 + 0.95 * 0.01, 0.035), abs=1e-12)
    with pytest.raises(ValueError, match="centre_lead_s"):
        ReferenceFollower(tr, centre_lead_s=-1.0)


def test_the_protocols_pose_is_the_operators_centre():
    from mrlab.devices.sim_adapter import operator_centre, operator_lead

    assert operator_lead(get_protocol("angle_compensation")) == get_protocol("angle_compensation").params["lead_s"]
    assert operator_lead(get_protocol("staircase")) == 0.0 and operator_lead(None) == 0.0

    proto = get_protocol("angle_compensation")
    assert operator_centre(proto) == (proto.params["pose_q1_m"], proto.params["pose_q2_m"])
    assert operator_centre(proto.with_params(pose_q1_m=0.035, pose_q2_m=0.02)) == (0.035, 0.02)
    assert operator_centre(get_protocol("staircase")) == (0.0, 0.0) and operator_centre(None) == (0.0, 0.0)


def test_axes_the_operator_does_not_move_pass_through():
    f = ReferenceFollower(Tracking(0.1, 0.9, 1e-3, 0.01))
    out = f.step(0.001, (math.nan, 0.004, 0.003))
    assert math.isnan(out[0]) and out[2] == 0.003
    assert out[1] == pytest.approx(0.9 * 0.004, abs=1e-6)


def test_refuses_bad_tracking_and_time_going_back():
    for bad in (dict(delay_s=-0.1), dict(gain=math.nan), dict(drift_m=math.inf)):
        kw = dict(delay_s=0.2, gain=0.95, drift_m=1e-3, drift_hz=0.01) | bad
        with pytest.raises(ValueError, match="operator tracking"):
            Tracking(**kw)
    f = ReferenceFollower(Tracking(0.2, 0.95, 0.0, 0.01))
    f.step(1.0, (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="time went back"):
        f.step(0.5, (0.0, 0.0, 0.0))


def test_parameters_come_from_the_operator_section():
    p = load_parameters()
    tr = Tracking.from_params(p)
    assert (tr.delay_s, tr.gain, tr.drift_m, tr.drift_hz) == (p.operator_visual_delay_s, p.operator_tracking_gain,
                                                              p.operator_drift_m, p.operator_drift_hz)


def _drive(ad: SimAdapter, q: np.ndarray, dt: float = 1e-3) -> np.ndarray:
    """Hold the human command at q (m, on q1 and q2) for len(q) cycles; master_q1 read back."""
    ad.configure()
    ad.activate(0.0)
    cmd = DeviceCommand()
    out = np.empty(len(q))
    for k, v in enumerate(q):
        s = ad.read(k * dt, dt)
        out[k] = s["master_q1"]
        cmd.human_q1_m = cmd.human_q2_m = float(v)
        cmd.human_z_m = 0.0
        ad.write(k * dt, dt, cmd)
    ad.deactivate()
    ad.shutdown()
    return out


def test_on_the_adapter_the_operator_lags_and_the_hand_gives_way():
    """A 10 mm ramp on both angulation handles at 20 mm/s, 15 ft: without the operator the
    human master is the command; with it, the master follows 0.2 s late and 5 % short
    (the joystick rigid, the default); with the hand on the joystick's lines too, while it pushes the line through the slave's seal friction it yields against the
    hand's 3500 N/m (lag of order (8 N stiction + 2 N master friction + viscous) / k_h,
    measured 3.3 mm); when the slave's friction gives way it overshoots (measured 3.2 mm,
    the operator's correction has wound up), then settles within the 0.1 mm the operator
    does not perceive (measured 0.11 mm at 4 s)."""
    n = 4000
    t = np.arange(n) * 1e-3
    q = np.clip(0.02 * (t - 0.1), 0.0, 0.01)
    quiet = dict(sensors_encoder_resolution_m=1e-9, operator_drift_m=0.0)
    rigid = _drive(SimAdapter(tubing_length_m=4.572, params=quiet), q)
    held = _drive(SimAdapter(tubing_length_m=4.572, params=quiet, operator=True, hand_lines=(0, 1, 2)), q)
    followed = _drive(SimAdapter(tubing_length_m=4.572, params=quiet, operator=True), q)  # the joystick rigid
    np.testing.assert_allclose(rigid[1:], q[:-1], atol=1e-6)
    p = load_parameters()
    late = p.operator_tracking_gain * np.interp(t - p.operator_visual_delay_s - 1e-3, t, q, left=0.0)  # read: last cycle's
    np.testing.assert_allclose(followed, late, atol=1e-6)
    intent = p.operator_tracking_gain * np.interp(t - p.operator_visual_delay_s + 1e-3, t, q, left=0.0)
    np.testing.assert_array_equal(held[t < p.operator_visual_delay_s + 0.1], 0.0)  # not before the delay
    moving = (t > 0.35) & (t < 0.8)
    lag = intent[moving] - held[moving]
    push_n = p.angulation_stiction_n + p.angulation_human_coulomb_n + p.angulation_viscous_n_s_m * 0.02
    assert np.all(lag > 0) and lag.max() < push_n / p.operator_hand_stiffness_n_m  # yields against the line
    assert 1e-3 < np.max(held - intent) < 4e-3  # overshoot once the slave breaks away
    assert abs(held[-1] - intent[-1]) < 1.5 * p.operator_perception_m  # corrected at rest


def test_the_operator_rule_is_the_protocols_displayed_reference():
    from mrlab.devices import safety
    from mrlab.devices.modes import reference_from_protocol

    assert operator_follows(reference_from_protocol(get_protocol("angle_compensation"), 100.0, safety.Limits()))
    assert not operator_follows(reference_from_protocol(get_protocol("staircase"), 100.0, safety.Limits()))
    assert not operator_follows(None)
