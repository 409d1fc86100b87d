"""Physics of the simulator on cases with a known answer (and ones that must fail)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mrlab.sim import Command, Robot, line_geometry, load_parameters
from mrlab.sim import kernel as K
from mrlab.sim.params import line_vectors


def test_line_geometry_follows_poiseuille_and_korteweg():
    p = load_parameters()
    g = line_geometry(p, 12.192)
    d = p["tubing"]["inner_diameter_m"]
    r = p["tubing"]["friction_factor"] * 128 * p["fluid"]["viscosity_pa_s"] * 12.192 / (math.pi * d**4)
    assert g.resistance_pa_s_m3 == pytest.approx(r, rel=1e-12)
    assert g.delay_s == pytest.approx(12.192 / g.wave_speed_m_s)
    # a longer line: proportionally more resistance, compliance and delay
    g2 = line_geometry(p, 2 * 12.192)
    assert g2.resistance_pa_s_m3 == pytest.approx(2 * g.resistance_pa_s_m3)
    assert g2.compliance_m3_pa == pytest.approx(2 * g.compliance_m3_pa)
    assert g2.delay_s == pytest.approx(2 * g.delay_s)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_line_geometry_rejects_bad_length(bad):
    with pytest.raises(ValueError, match="tubing_length_m"):
        line_geometry(load_parameters(), bad)


def test_stiction_below_coulomb_is_refused():
    with pytest.raises(ValueError, match="stiction_n must be >= angulation_coulomb_n"):
        line_vectors(load_parameters(angulation_stiction_n=1.0), 10.0, np.random.default_rng(0))


def _ramp(robot: Robot, axis: int, target: float, seconds: float, **kw):
    """Move the human master on `axis` to `target` linearly over `seconds` (no violent steps:
    a 1 ms step cavitates the line, as a real one would)."""
    n = int(seconds * 1000)
    s = None
    for k in range(n):
        h = [0.0, 0.0, 0.0]
        h[axis] = target * (k + 1) / n
        s = robot.step(1e-3, Command(human=tuple(h), **kw))
    return s


def _hold(robot: Robot, cmd: Command, seconds: float):
    s = None
    for _ in range(int(seconds * 1000)):
        s = robot.step(1e-3, cmd)
    return s


def test_blocked_slave_pressure_equals_volume_over_compliance():
    """Slave held (stuck), master pushes 0.1 mm: the displaced volume goes into the walls
    and the isothermal trapped air, A dx = C_wall P + V_air P / (P_atm + P). Mean of the
    last 0.5 s within 2 % (sensor noise 150 Pa rms averages out; the slosh has decayed)."""
    from scipy.optimize import brentq

    no_leak = load_parameters(angulation_leak_push_m3_pa_s=0.0, angulation_leak_pull_m3_pa_s=0.0)
    r = Robot(no_leak, tubing_length_m=4.6, seed=0)
    _hold(r, Command(human=(1e-4, 0.0, 0.0)), 2.0)
    meas = np.mean([r.step(1e-3, Command(human=(1e-4, 0.0, 0.0))).line1 for _ in range(500)])
    p = r.params
    g = line_geometry(p, 4.6)
    ang = p["angulation"]
    v_air, patm = ang["master_air_m3"] + ang["slave_air_m3"], p["fluid"]["atmosphere_pa"]
    dv = ang["human_area_m2"] * 1e-4
    expected = brentq(lambda x: g.compliance_m3_pa * x + v_air * x / (patm + x) - dv, 0.0, 1e6)
    assert abs(r.state[0, K.S_XS]) < 1e-9  # the slave never broke away
    assert meas == pytest.approx(expected, rel=0.02)


def test_stiction_holds_small_pressure_and_yields_large():
    """A 0.3 mm master step stays below the breakaway force: the slave does not move; a 6 mm
    step exceeds it: the slave follows to within the dead zone (3 mm)."""
    r = Robot(tubing_length_m=12.19, seed=0)
    _ramp(r, 0, 3e-4, 0.2)
    s = _hold(r, Command(human=(3e-4, 0.0, 0.0)), 1.5)
    assert abs(s.slave_q1) < 5e-5
    _ramp(r, 0, 6e-3, 0.5)
    s = _hold(r, Command(human=(6e-3, 0.0, 0.0)), 3.0)
    assert 3e-3 < s.slave_q1 < 6e-3


def test_insertion_axis_is_low_friction_one_to_one():
    r = Robot(tubing_length_m=4.572, seed=0)
    _ramp(r, 2, 0.02, 0.5)
    s = _hold(r, Command(human=(0.0, 0.0, 0.02)), 2.0)
    assert s.slave_z == pytest.approx(0.02, abs=1e-3)


def test_longer_line_is_slower():
    """Step response of the angulation line: the 45 ft line reaches half of a 10 mm step
    later than the 15 ft line."""
    def t_half(length_m: float) -> float:
        r = Robot(tubing_length_m=length_m, seed=0)
        for k in range(3000):
            s = r.step(1e-3, Command(human=(0.01, 0.0, 0.0)))
            if s.slave_q1 > 0.004:
                return k * 1e-3
        raise AssertionError("never reached half")
    assert t_half(13.7) > t_half(4.6) + 0.05


def test_membrane_punctures_then_friction():
    setup = {"load": ("none", "none", "membrane"), "x0_m": (0.0, 0.0, 0.004)}
    r = Robot(tubing_length_m=4.572, seed=0, setup=setup)
    peak, punct = 0.0, False
    for k in range(1000):  # 45 mm/s for 1 s
        s = r.step(1e-3, Command(human=(0.0, 0.0, 0.045 * (k + 1) * 1e-3)))
        peak = max(peak, s.needle_force)
        punct = punct or r.state[2, K.S_PUNCT] > 0.5
    assert punct
    assert 1.5 < peak < 2.5
    assert s.needle_force < 0.7 * peak  # after the puncture only shaft friction remains


def test_motor_pressure_loop_absorbs_human_volume():
    """Motor servo regulating 0 gauge: the human master's push ends up in the motor master
    (mirror image), the line stays near 0 and the slave does not move."""
    r = Robot(tubing_length_m=12.19, seed=0)
    _ramp(r, 0, 5e-3, 1.0, pressure_loop=(True, True, True))
    s = _hold(r, Command(human=(5e-3, 0, 0), pressure_loop=(True, True, True)), 1.0)
    assert abs(s.line1) < 1500
    assert s.motor_q1 == pytest.approx(-5e-3, abs=3e-4)
    assert abs(s.slave_q1) < 2e-4


def test_step_is_deterministic_and_reset_restarts():
    r = Robot(tubing_length_m=9.0, seed=3)
    a = [r.step(1e-3, Command(human=(1e-3 * k / 100, 0, 0))).as_dict() for k in range(200)]
    r.reset()
    b = [r.step(1e-3, Command(human=(1e-3 * k / 100, 0, 0))).as_dict() for k in range(200)]
    assert a == b
    assert r.t_s == pytest.approx(0.2)


def test_step_rejects_bad_input():
    r = Robot(tubing_length_m=9.0)
    with pytest.raises(ValueError, match="dt_s"):
        r.step(0.0, Command())
    with pytest.raises(ValueError, match="dt_s"):
        r.step(1.0, Command())
    with pytest.raises(ValueError, match="human"):
        Command(human=(0.0, 0.0))
    with pytest.raises(ValueError, match="motor_m"):
        Command(motor_m=(0.0, float("nan"), 0.0))
    with pytest.raises(ValueError, match="membrane"):
        Robot(tubing_length_m=9.0, setup={"load": ("membrane", "none", "none")})
    with pytest.raises(ValueError, match="unknown load"):
        Robot(tubing_length_m=9.0, setup={"load": ("glue", "none", "none")})


def test_imu_runs_at_100_hz_with_fk_angles():
    from mrlab.sim.sensors import needle_pose

    r = Robot(tubing_length_m=9.0, seed=0)
    fresh = np.flatnonzero([r.step(1e-3, Command()).imu_fresh for _ in range(1000)])
    assert fresh[0] == 0 and np.all(np.diff(fresh[1:]) == 10) and fresh.size == 101
    s = r.step(1e-3, Command())
    true = needle_pose(np.array(s.slave_q1), np.array(s.slave_q2))
    # bias (<= 0.004 rad) plus noise (0.0015 rad rms): within 0.01 rad of the FK
    assert abs(s.imu_theta - float(true["imu_theta"])) < 0.01
    q = np.array([s.imu_qw, s.imu_qx, s.imu_qy, s.imu_qz])
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-9)


def test_python_kernel_matches_compiled():
    """The plain-Python loop (benchmark baseline) is the same physics as the compiled one."""
    r = Robot(tubing_length_m=9.0, seed=0)
    n = 200
    t = np.arange(n) * 1e-3
    hum = np.zeros((n, 3))
    hum[:, 0] = 0.004 * np.sin(2 * np.pi * 2 * t)
    hum[:, 2] = 0.004 * np.sin(2 * np.pi * 2 * t)
    z = np.zeros((n, 3))
    outs = []
    for fn in (K.run_block, K.run_block_py):
        st, lp, lq = K.new_state(r.n_segments)
        out = np.zeros((n, 3, K.NO))
        fn(st, lp, lq, r.p, 1e-4, 10, hum, z, z, z, z, out)
        outs.append(out)
    np.testing.assert_allclose(outs[0], outs[1], rtol=1e-9, atol=1e-12)


def _insertion_push(params, speed_m_s: float, seconds: float = 1.0) -> tuple[float, float]:
    """Human master pushes z at a constant speed (no load, 45 mm within the +-58 mm
    stroke): mean line-3 pressure and slave speed over the last 0.4 s."""
    r = Robot(params, tubing_length_m=4.572, seed=0)
    p, z = [], []
    n = int(seconds * 1000)
    for k in range(n):
        s = r.step(1e-3, Command(human=(0.0, 0.0, speed_m_s * (k + 1) * 1e-3)))
        if k >= n - 400:
            p.append(s.line3)
            z.append(s.slave_z)
    return float(np.mean(p)), float((z[-1] - z[0]) / 0.399)


def test_unsteady_damping_is_no_drag_at_constant_speed():
    """The insertion axis's unsteady damping (-b_u (v - v_lp)) vanishes at constant speed:
    at 45 mm/s (C1) the line pressure is the steady drag only; the same damping as a
    steady damper (the former calibration) costs b v = 1.7 N more at the needle."""
    p = load_parameters()
    ins = p["insertion"]
    assert ins["unsteady_damping_n_s_m"] > 10 * ins["viscous_n_s_m"]
    steady_equiv = p.replace(insertion_viscous_n_s_m=ins["viscous_n_s_m"] + ins["unsteady_damping_n_s_m"],
                             insertion_unsteady_damping_n_s_m=0.0)
    a0 = ins["slave_area_m2"]
    p_dyn, v_dyn = _insertion_push(p, 0.045)
    p_ss, v_ss = _insertion_push(steady_equiv, 0.045)
    assert v_dyn == pytest.approx(0.045, rel=0.02) and v_ss == pytest.approx(0.045, rel=0.02)
    extra = (p_ss - p_dyn) * a0  # N at the needle
    assert extra == pytest.approx(ins["unsteady_damping_n_s_m"] * 0.045, rel=0.1)
    assert p_dyn * a0 < 0.6  # steady film drag + Poiseuille line loss


def test_unsteady_damping_damps_the_line_slosh():
    """A 2 mm step of the motor master on z through 15 ft: without the unsteady damping
    the water column rings on the line compliance (40 % overshoot); with it, it is
    damped to well under half of that."""
    def overshoot(params) -> float:
        r = Robot(params, tubing_length_m=4.572, seed=0)
        zs = [r.step(1e-3, Command(motor_m=(0.0, 0.0, 0.002))).slave_z for _ in range(1500)]
        return max(zs) / float(np.mean(zs[-300:])) - 1.0

    p = load_parameters()
    bare = p.replace(insertion_unsteady_damping_n_s_m=0.0)
    assert overshoot(p) < 0.25 < overshoot(bare)


def _held_handle(params, f_hz: float) -> tuple[float, float]:
    """Motor master sweeping 1 mm at f_hz on z through 15 ft, human master held at 0
    (z11r = 0): (slave amplitude, correlation of the handle's motion with the line
    pressure) over the last second of two."""
    r = Robot(params, tubing_length_m=4.572, seed=0)
    n = 2000
    t = np.arange(1, n + 1) * 1e-3
    z = np.zeros((n, 3))
    mref = z.copy()
    mref[:, 2] = 1e-3 * np.sin(2 * np.pi * f_hz * t)
    out = np.zeros((n, 3, K.NO))
    r.advance(1e-3, z, z, mref, z, z, out)
    last = slice(n // 2, n)
    xh, pm, xs = (out[last, 2, f] for f in (K.O_XH, K.O_PM, K.O_XS))
    corr = float(np.corrcoef(xh, pm)[0, 1]) if np.ptp(xh) > 0 else 0.0
    return float(np.ptp(xs) / 2), corr


def test_held_handle_gives_way_below_its_resonance_and_not_at_20_hz():
    """The operator's hand on the held insertion handle (N2's z11r = 0): at the line's
    2.5 Hz resonance the handle retreats as the pressure rises (a compliance) and the slave
    moves less than with a rigid handle; at C1's 20 Hz, far above the hand's ~6.7 Hz
    resonance, its mass moves it with the pressure (a negative compliance), and the assist
    reaches the slave undiminished."""
    p = load_parameters()
    assert p.operator_hand_mass_kg > 0
    rigid = p.replace(operator_hand_mass_kg=0.0)
    s_hand, c_hand = _held_handle(p, 2.5)
    s_rigid, c_rigid = _held_handle(rigid, 2.5)
    assert c_rigid == 0.0 and c_hand < -0.5
    assert s_hand < 0.9 * s_rigid
    s_hand20, c_hand20 = _held_handle(p, 20.0)
    s_rigid20, _ = _held_handle(rigid, 20.0)
    assert c_hand20 > 0.5
    assert s_hand20 > 0.95 * s_rigid20
