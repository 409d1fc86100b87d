"""Calibration: each protocol run through the simulator, measured with the validators'
own code (`mrlab.validate`: spec v1 checks and their analysis primitives), against the
paper's figures (SPECS.md) with the tolerances stated per test.

Known gaps, stated rather than hidden: C4 is a calibration target of the C3 experiment's
unpublished inputs (the path's pose and speed, the operator's drift), not a prediction
(docs/simulator.md C3/C4). A5 has no published lag: the spec derives its
limits from A6 (single pole at 1 Hz + 0.1 s delay: a ramp lags 0.26 s), and A5 is checked
here for consistency with the simulated A6. C1's three reductions (mean load, mean line
pressure, needle deflection) all land in the paper's 25-50 %: the insertion axis's
damping acts on velocity changes, not as a steady drag at the 45 mm/s push (parameters.toml).
"""

from __future__ import annotations

import numpy as np
import pytest

from mrlab.sim import load_parameters, simulate
from mrlab.units import PSI_PA
from mrlab.validate import load_spec, validate_run

FT = 0.3048


def verdicts(run, baseline=None) -> dict:
    res = validate_run(run, load_spec(), baseline=baseline)
    return {v.to_dict()["check_id"]: v.to_dict() for v in res.verdicts}


@pytest.fixture(scope="module")
def staircase():
    return verdicts(simulate("staircase", tubing_length_m=40 * FT, seed=1))


@pytest.fixture(scope="module")
def chirp40():
    return verdicts(simulate("chirp", tubing_length_m=40 * FT, seed=1))


def test_a1_motion_correlation(staircase):
    # slope of settled slave vs master levels per direction: paper 0.945 / 0.975, +-0.02
    assert staircase["motion_transmission.slope_compression"]["value"] == pytest.approx(0.945, abs=0.02)
    assert staircase["motion_transmission.slope_tension"]["value"] == pytest.approx(0.975, abs=0.02)
    assert staircase["motion_transmission.slope_compression"]["value"] < staircase["motion_transmission.slope_tension"]["value"]
    assert staircase["motion_transmission.pearson_compression"]["value"] > 0.99


def test_a2_dead_zone(staircase):
    # worst reversal: paper 2.5 mm, +-0.5 mm
    assert staircase["motion_transmission.dead_zone"]["value"] == pytest.approx(2.5e-3, abs=0.5e-3)


def test_a3_a4_hold_pressures_and_holding_force(staircase):
    # peak in holds ~5 psi (+-1.5 psi), settled 2.3 psi (+-0.6 psi), holding force ~5.7 N (+-1.5 N)
    assert staircase["motion_transmission.hold_pressure_peak"]["value"] == pytest.approx(5 * PSI_PA, abs=1.5 * PSI_PA)
    assert staircase["motion_transmission.hold_pressure_settled"]["value"] == pytest.approx(2.3 * PSI_PA, abs=0.6 * PSI_PA)
    assert staircase["motion_transmission.holding_force"]["value"] == pytest.approx(5.7, abs=1.5)


def test_a2_discriminates_a_frictionless_robot():
    """The same measurement on a robot with a fifth of the seal friction misses A2."""
    p = load_parameters(angulation_coulomb_n=1.3, angulation_stiction_n=1.6)
    v = verdicts(simulate("staircase", tubing_length_m=40 * FT, seed=1, params=p))
    assert v["motion_transmission.dead_zone"]["value"] < 1.0e-3


def test_a6_bandwidth_and_delay_40ft(chirp40):
    # single pole + delay fit: paper 1 Hz (+-0.15 Hz) and 0.1 s (+-0.03 s) over 40 ft
    assert chirp40["frequency_response.coherence"]["value"] > 0.9
    assert chirp40["frequency_response.bandwidth"]["value"] == pytest.approx(1.0, abs=0.15)
    assert chirp40["frequency_response.delay"]["value"] == pytest.approx(0.1, abs=0.03)


def test_a6_shorter_line_is_faster(chirp40):
    v15 = verdicts(simulate("chirp", tubing_length_m=15 * FT, seed=1))
    assert v15["frequency_response.bandwidth"]["value"] > chirp40["frequency_response.bandwidth"]["value"] + 0.1
    assert v15["frequency_response.delay"]["value"] < chirp40["frequency_response.delay"]["value"] - 0.03


def test_a5_trapezoid_tracking_consistent_with_a6(chirp40):
    v = verdicts(simulate("trapezoid", tubing_length_m=40 * FT, seed=1))
    bw = chirp40["frequency_response.bandwidth"]["value"]
    delay = chirp40["frequency_response.delay"]["value"]
    # a ramp through a single pole + delay lags by 1 / (2 pi f_pole) + delay; +-0.08 s for the dead zone
    assert v["dynamic_tracking.lag"]["value"] == pytest.approx(1 / (2 * np.pi * bw) + delay, abs=0.08)
    assert v["dynamic_tracking.rms_error"]["value"] < 5e-3


@pytest.fixture(scope="module")
def steps15():
    return verdicts(simulate("insertion_steps", tubing_length_m=15 * FT, seed=1))


def test_n1_n4_insertion_motion(steps15):
    assert steps15["insertion_motion.motion_ratio"]["value"] == pytest.approx(1.0, abs=0.05)  # N1 ~1:1
    assert steps15["insertion_motion.small_step_loss"]["value"] < 0.05  # N4 < 5 % at 0.2 mm


def test_n2_insertion_bandwidth_15ft(steps15):
    """N2 as the unbiased time-domain fit reads it, z12r -> z_s through 15 ft: paper 2.25 Hz.
    The insertion line's unsteady damping is calibrated on it at 32 line sections (3.17 Hz
    at the 8-section calibration's 38 N s/m), as far as C1 allows: its 20 Hz assist passes
    the same damping, and above 45 N s/m the 40 ft C1 reductions sit at a puncture
    threshold (test_convergence). So N2 reads ~2.75 Hz, 22 % above the paper (docs/simulator.md)."""
    bw = steps15["insertion_motion.bandwidth"]
    assert bw["status"] == "pass" and 2.25 <= bw["value"] <= 2.85


def test_n3_n5_force_transparency_30ft():
    v = verdicts(simulate("insertion_force", tubing_length_m=30 * FT, seed=1))
    assert v["insertion_force.transparency_push"]["value"] >= 0.85
    assert v["insertion_force.transparency_pull"]["value"] >= 0.85
    assert v["insertion_force.sensitivity"]["value"] >= 0.5


def _hold_ratio(run, force_n: float) -> float:
    t, fm = run.signal("master_force")
    _, fn = run.signal("needle_force")
    sel = np.abs(fm - force_n) < 0.02
    return float(np.mean(fn[sel]) / force_n)


def test_n3_needle_never_gets_more_than_the_master_gives():
    """45 ft, the longest line: in every hold the needle force is below the master's
    (Coulomb friction of both graphite pistons; the operator's hand damps the water column,
    so its overshoot no longer locks a needle force above the push, as with a rigid force
    source: hold ratio 1.02 before). The loss falls with force: at 0.5 N 30-50 % is lost
    (paper N5/N3), at 3 N under 10 %."""
    run = simulate("insertion_force", tubing_length_m=45 * FT, seed=1)
    ratios = {f: _hold_ratio(run, f) for f in (0.5, 1.0, 2.0, 3.0, -0.5, -3.0)}
    assert all(r < 1.0 for r in ratios.values()), ratios
    assert 0.5 <= ratios[0.5] <= 0.7 and 0.5 <= ratios[-0.5] <= 0.7
    assert ratios[0.5] < ratios[1.0] < ratios[2.0] < ratios[3.0]
    assert ratios[3.0] > 0.9
    # at a hold the pressure is the same along the line: the ratio does not depend on length
    short = simulate("insertion_force", tubing_length_m=15 * FT, seed=1)
    for f, r in ratios.items():
        assert _hold_ratio(short, f) == pytest.approx(r, abs=0.02), f


def test_c1_assisted_penetration():
    from mrlab.validate.checks.penetration import measure_penetration

    base = simulate("penetration_baseline", tubing_length_m=15 * FT, seed=1)
    run = simulate("penetration", tubing_length_m=15 * FT, seed=1)
    t, f = base.signal("needle_force")
    pen = measure_penetration(t, f, drop_window_s=0.05, contact_frac=0.1, smooth_s=0.1)
    assert pen.peak_force_n == pytest.approx(1.97, abs=0.15)  # unassisted peak before puncture
    v = verdicts(run, baseline=base)
    # 20 Hz: paper 25-50 % less deflection, mean reaction force and mean line pressure;
    # the peak falls too (the paper gives no figure for it)
    for name in ("mean_force_reduction", "mean_pressure_reduction", "deflection_reduction"):
        assert 0.25 <= v[f"penetration.{name}"]["value"] <= 0.5, name
    assert 0.1 <= v["penetration.peak_force_reduction"]["value"] <= 0.5


def test_c1_insertion_drag_at_constant_speed_is_small():
    """Free advance at C1's 45 mm/s (no phantom): the line pressure carries ~0.5 N of drag
    (line loss + water film), not the ~1.8 N a steady 39 N s/m damper put under it."""
    from mrlab.protocols import get_protocol

    run = simulate(get_protocol("penetration_baseline").with_params(skin_gap_m=0.05), tubing_length_m=15 * FT, seed=1)
    t, p = run.signal("line3")
    cruise = (t > 1.3) & (t < 1.6)  # steady 45 mm/s, long after the start
    assert 0.0 < float(np.mean(p[cruise])) * 6.75e-5 < 0.6  # P x A_0 in N (G6)


def test_c2_virtual_fixture():
    run = simulate("virtual_fixture", tubing_length_m=40 * FT, seed=1)
    v = verdicts(run)
    for name in ("fault_threshold", "switch_latency", "pressure_regulated", "motor_mirrors_human"):
        assert v[f"virtual_fixture.{name}"]["status"] == "pass", (name, v[f"virtual_fixture.{name}"])
    assert any(e["kind"] == "fault" for e in run.events)


def test_c3_c4_angle_compensation():
    """Errors of the IMU against the digital reference the compensation tracks (logged
    with the IMU, as the validators read it), split at 57 s. C4's four rms calibrate the
    C3 experiment's unpublished inputs (the path's pose and speed, mrlab.protocols.inputs;
    the operator's drift, [operator]); the simulated operator follows 0.2 s late, 5 % short
    about the pose, drifting 4 mm: theta OL/CL rms 3.6/2.95 deg (paper 3.81/2.95), phi
    2.0/1.3 deg (paper 2.19/1.17), so the feedback removes 17 % and 35 % of the error
    (paper 23 % and 47 %; docs/simulator.md C3/C4)."""
    run = simulate("angle_compensation", tubing_length_m=40 * FT, seed=1)
    imu = run.topics["/needle/imu"]
    t = imu.t_ns * 1e-9
    th, ph = imu.columns["theta_rad"], imu.columns["phi_rad"]
    rt, rp = imu.columns["theta_ref_rad"], imu.columns["phi_ref_rad"]
    e = np.degrees(np.stack([np.angle(np.exp(1j * (th - rt))), ph - rp], axis=1))
    ol, cl = (t > 1.0) & (t < 57.0), t > 58.0
    rms = lambda x: float(np.sqrt(np.mean(x**2)))  # noqa: E731
    for got, paper in ((rms(e[ol, 0]), 3.81), (rms(e[cl, 0]), 2.95), (rms(e[ol, 1]), 2.19), (rms(e[cl, 1]), 1.17)):
        assert 0.7 * paper < got < 1.3 * paper, (got, paper)  # C4's rms (the calibration targets), +-30 %
    # the feedback's improvement inside the agreement bands (theta [0.1, 0.35], phi [0.3, 0.6])
    assert 0.1 < 1 - rms(e[cl, 0]) / rms(e[ol, 0]) < 0.35 and 0.3 < 1 - rms(e[cl, 1]) / rms(e[ol, 1]) < 0.6
    assert abs(e[cl, 0].mean()) < 0.5 and abs(e[cl, 1].mean()) < 0.2  # C4: closed-loop means near 0
    # what the controller and the validator compare with is the protocol's digital reference
    from mrlab.protocols import get_protocol

    proto = get_protocol("angle_compensation")
    r = proto.reference(1000.0)
    k = np.round(t * 1000.0).astype(int) - 1  # the reference on t = (k + 1) / rate
    np.testing.assert_allclose(np.stack([rt, rp], axis=1), r.angle_ref_rad[k], atol=1e-12)
    # ...and the human master follows the intended path as the operator model says: in the
    # open loop, late by the visuomotor delay (best shift within a cycle or two of it) and short
    p = load_parameters()
    tm, m1 = run.signal("master_q1")
    w = (tm > 5.0) & (tm < 55.0)
    shifts = np.arange(150, 251)
    c1 = proto.params["pose_q1_m"]  # the operator's undershoot acts about the path's pose
    # the drift is a sinusoid at drift_hz of a seed-drawn phase: regressed out of each residual
    tw = tm[w]
    drift = np.stack([np.ones_like(tw), np.sin(2 * np.pi * p.operator_drift_hz * tw),
                      np.cos(2 * np.pi * p.operator_drift_hz * tw)], axis=1)

    def after_drift(x: np.ndarray) -> float:
        return rms(x - drift @ np.linalg.lstsq(drift, x, rcond=None)[0])

    raw = [m1[w] - c1 - p.operator_tracking_gain * (r.human[np.flatnonzero(w) - d, 0] - c1) for d in shifts]
    resid = [after_drift(x) for x in raw]
    assert abs(shifts[int(np.argmin(resid))] * 1e-3 - p.operator_visual_delay_s) <= 3e-3
    assert min(resid) < 0.1 * p.operator_drift_m  # what is left is the encoder and the slave's reaction
    assert rms(raw[int(np.argmin(resid))]) < 1.5 * p.operator_drift_m  # before: the drift


def test_c4_theta_phi_ratio_is_set_by_the_error_direction():
    """docs/simulator.md (C3/C4, why phi missed): over the mid-stroke stand-in path's poses,
    an error on the lines gives theta rms / phi rms of 5.7 when both lines err alike and
    independently, 2.5 for q1 alone and 22 for q2 alone, never the paper's open-loop
    3.81 / 2.19 = 1.74; only errors near the direction that leaves theta still (dq2 ~ 0.44
    dq1) do. At the calibrated pose (32.5, 32.5 mm) the per-line ratio falls to ~4 and a
    common-mode error (the operator's lag and drift on a common-mode path) gives < 1: the
    paper's 1.74 lies between, as the simulated 1.7-1.8 does."""
    from mrlab.protocols import get_protocol
    from mrlab.sim.fktable import fk_table

    kin = fk_table()
    stand_in = get_protocol("angle_compensation").with_params(pose_q1_m=0.0, pose_q2_m=0.0, path_speed=1.0)
    q = stand_in.reference(20.0).human[:, :2]
    jac = np.array([np.asarray(kin.angles_and_jacobian(a, b)[1], float) for a, b in q])  # rad/m
    rms = lambda x: float(np.sqrt(np.mean(x**2)))  # noqa: E731
    ind = np.sqrt(np.mean(jac[:, 0, 0]**2 + jac[:, 0, 1]**2) / np.mean(jac[:, 1, 0]**2 + jac[:, 1, 1]**2))
    q1_only = rms(jac[:, 0, 0]) / rms(jac[:, 1, 0])
    q2_only = rms(jac[:, 0, 1]) / rms(jac[:, 1, 1])
    paper = 3.81 / 2.19
    assert 5.0 < ind < 6.5 and 2.2 < q1_only < 2.8 and q2_only > 15  # the documented ratios
    assert min(ind, q1_only, q2_only) > 1.3 * paper
    # the theta-null direction: dq2 = r dq1 with J_theta . (1, r) = 0
    r = -jac[:, 0, 0] / jac[:, 0, 1]
    assert 0.35 < float(np.median(r)) < 0.55
    # at the calibrated pose
    q = get_protocol("angle_compensation").reference(20.0).human[:, :2]
    jac = np.array([np.asarray(kin.angles_and_jacobian(a, b)[1], float) for a, b in q])
    ind = np.sqrt(np.mean(jac[:, 0, 0]**2 + jac[:, 0, 1]**2) / np.mean(jac[:, 1, 0]**2 + jac[:, 1, 1]**2))
    common = rms(jac[:, 0, 0] + jac[:, 0, 1]) / rms(jac[:, 1, 0] + jac[:, 1, 1])
    assert 3.0 < ind < 4.5 and common < 1.0 < paper < ind
