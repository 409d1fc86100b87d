"""C3's unpublished experiment (docs/simulator.md C3/C4, "The C3 calibration"): every
posed and sped-up path stays inside the stroke limits and G9 (fast); the calibration
(`-m slow`, 108 runs, ~5 min at 2 processes) sweeps the path's pose along the common-mode
diagonal, its speed and the operator's drift at 40 ft, seeds 0-2, fits C4's four rms
(least squares in log space of the seed means, speed <= SPEED_MAX) and checks the fit is
the declared inputs (mrlab.protocols.inputs, [operator] drift_m), each rms inside +-30 %."""

from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from mrlab.devices import safety
from mrlab.kinematics import forward_from_mid
from mrlab.kinematics.fk import sagittal_axial
from mrlab.protocols import get_protocol
from mrlab.protocols.inputs import ANGLE_COMPENSATION
from mrlab.units import FT_M

PAPER = {"theta_ol": 3.81, "theta_cl": 2.95, "phi_ol": 2.19, "phi_cl": 1.17}  # C4, deg rms: the calibration targets
SPEED_MAX = 4.0  # the top sine 0.13 Hz x 4 = 0.52 Hz: half the 40 ft line's A6 bandwidth (1 Hz)
DIAGONAL_MM = (30, 32.5, 35)
SPEEDS = (2.5, 3.0, 3.5)
DRIFTS_MM = (3, 4, 5, 6)
POSES = [(c, c, 1.0) for c in (0, 10, 20, 30, 35, 37)] + [(35, -35, 1.0), (38, 20, 1.0), (30, 30, 1.3), (20, 20, 1.7)]


def posed(q1_mm: float, q2_mm: float, k: float = 1.0, speed: float = 1.0):
    base = get_protocol("angle_compensation")
    return base.with_params(pose_q1_m=q1_mm * 1e-3, pose_q2_m=q2_mm * 1e-3, path_speed=speed,
                            common_m=k * base.params["common_m"], differential_m=k * base.params["differential_m"])


def test_the_posed_path_stays_in_the_stroke_and_in_g9():
    """Every pose of the sweep, at every speed, and the protocol's default: the reference
    inside the session's stroke limit and, after the 3 s lead-in, the needle within G9's
    ranges (sagittal -40..21 deg, axial within -65.5..50 deg) and within 45 deg of the
    vertical (G9's requirement)."""
    lim = safety.Limits()
    cases = [posed(a, b, k, s) for a, b, k in POSES for s in (1.0, SPEED_MAX)] + [get_protocol("angle_compensation")]
    for p in cases:
        ref = p.reference(10.0)
        assert np.all(np.abs(ref.human[:, :2]).max(axis=0) < lim.stroke_m[:2]), p.params
        fk = forward_from_mid(ref.human[30:, 0], ref.human[30:, 1])
        sag, ax = (np.degrees(x) for x in sagittal_axial(fk.needle_dir))
        assert sag.min() > -40 and sag.max() < 21 and ax.min() > -65.5 and ax.max() < 50, p.params
        assert np.degrees(fk.phi_rad).max() < 45, p.params
    d = get_protocol("angle_compensation").params
    assert (d["pose_q1_m"], d["pose_q2_m"], d["path_speed"]) == tuple(ANGLE_COMPENSATION[k].value for k in
                                                                       ("pose_q1_m", "pose_q2_m", "path_speed"))
    assert d["path_speed"] <= SPEED_MAX


def c4_at(args: tuple[float, float, float, float, float, int]) -> dict[str, float]:
    """C4's figures (deg, 1) of one run at 40 ft, from the validator's verdicts; the
    operator's drift in mm (None: the parameter file's)."""
    from mrlab.sim import simulate
    from mrlab.sim.parameters import load_parameters
    from mrlab.validate import load_spec, validate_run

    q1_mm, q2_mm, k, speed, drift_mm, seed = args
    params = load_parameters(operator_drift_m=drift_mm * 1e-3)
    run = simulate(posed(q1_mm, q2_mm, k, speed), tubing_length_m=40 * FT_M, seed=seed, params=params)
    v = {x.check_id: x for x in validate_run(run, load_spec()).verdicts}
    out: dict[str, float] = {}
    for ax in ("theta", "phi"):
        d = v[f"angle_compensation.{ax}_improvement"].details
        out[f"{ax}_ol"] = math.degrees(d["open_rms_rad"])
        out[f"{ax}_cl"] = math.degrees(d["closed_rms_rad"])
    return out


@pytest.mark.slow
def test_the_c3_inputs_are_the_fit_of_c4():
    """The declared pose, speed and drift are the grid point with the least misfit
    J = sum over C4's four rms of ln(simulated / paper)^2 (seed means), each inside +-30 %;
    the speed sets the closed-loop rms (the lag the feedback cannot remove) and the drift
    the phi open-loop rms (the slow error it does remove)."""
    from mrlab.sim.parameters import load_parameters

    grid = [(c, c, 1.0, s, d) for c in DIAGONAL_MM for s in SPEEDS for d in DRIFTS_MM]
    jobs = [g + (seed,) for g in grid for seed in (0, 1, 2)]
    with ProcessPoolExecutor(2) as pool:
        res = list(pool.map(c4_at, jobs))
    mean = {g: {k: float(np.mean([r[k] for j, r in zip(jobs, res) if j[:5] == g])) for k in res[0]} for g in grid}
    cost = {g: sum(math.log(m[k] / PAPER[k]) ** 2 for k in PAPER) for g, m in mean.items()}
    for g in grid:
        m = mean[g]
        print(f"| {g[0]}, {g[1]} | {g[3]:g} | {g[4]:g} | {m['theta_ol']:.2f} | {m['theta_cl']:.2f} | "
              f"{m['phi_ol']:.2f} | {m['phi_cl']:.2f} | {cost[g]:.4f} |")
    best = min(grid, key=lambda g: (cost[g], g[3], g[4]))
    d = get_protocol("angle_compensation").params
    assert (best[0] * 1e-3, best[1] * 1e-3, best[3]) == pytest.approx((d["pose_q1_m"], d["pose_q2_m"], d["path_speed"]))
    assert best[4] * 1e-3 == pytest.approx(load_parameters().operator_drift_m)
    for k, paper in PAPER.items():
        assert 0.7 * paper < mean[best][k] < 1.3 * paper, (k, mean[best])
    at = lambda c, s, dr: mean[(c, c, 1.0, s, dr)]  # noqa: E731
    assert all(at(c, 2.5, 4)["theta_cl"] < at(c, 3.5, 4)["theta_cl"] for c in DIAGONAL_MM)  # speed: the CL floor
    assert all(at(c, 3.0, 3)["phi_ol"] < at(c, 3.0, 6)["phi_ol"] for c in DIAGONAL_MM)  # drift: phi's OL
