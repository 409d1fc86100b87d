"""C3's unpublished pose (docs/simulator.md C3/C4, "The pose sweep"): the posed path stays
inside the stroke limits and G9 (fast); the sweep (`-m slow`, 30 runs, ~5 min on one
core) measures C4's four figures and the open-loop theta/phi ratio over poses along the
common-mode diagonal, two off it and two larger amplitudes, at 40 ft, seeds 0-2, and
checks what the docs conclude: the pose sets the ratio (the paper's 1.74 is reached near
35 mm), but at every pose with a ratio near it all four rms figures are about half the
paper's, so no pose (and no path amplitude the stroke leaves) gives C4's magnitudes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mrlab.devices import safety
from mrlab.kinematics import forward_from_mid
from mrlab.kinematics.fk import sagittal_axial
from mrlab.protocols import get_protocol
from mrlab.units import FT_M

PAPER = {"theta_ol": 3.81, "phi_ol": 2.19, "theta_cl": 2.95, "phi_cl": 1.17}  # C4, deg rms
DIAGONAL_MM = (0, 10, 20, 30, 35, 37)
POSES = [(c, c, 1.0) for c in DIAGONAL_MM] + [(35, -35, 1.0), (38, 20, 1.0), (30, 30, 1.3), (20, 20, 1.7)]


def posed(q1_mm: float, q2_mm: float, k: float = 1.0):
    base = get_protocol("angle_compensation")
    return base.with_params(pose_q1_m=q1_mm * 1e-3, pose_q2_m=q2_mm * 1e-3,
                            common_m=k * base.params["common_m"], differential_m=k * base.params["differential_m"])


def test_the_posed_path_stays_in_the_stroke_and_in_g9():
    """Every pose of the sweep: the reference inside the session's stroke limit and, after
    the 3 s lead-in, the needle within G9's ranges (sagittal -40..21 deg, axial within
    -65.5..50 deg) and within 45 deg of the vertical (G9's requirement)."""
    lim = safety.Limits()
    for a, b, k in POSES:
        ref = posed(a, b, k).reference(10.0)
        assert np.all(np.abs(ref.human[:, :2]).max(axis=0) < lim.stroke_m[:2]), (a, b, k)
        fk = forward_from_mid(ref.human[30:, 0], ref.human[30:, 1])
        sag, ax = (np.degrees(x) for x in sagittal_axial(fk.needle_dir))
        assert sag.min() > -40 and sag.max() < 21 and ax.min() > -65.5 and ax.max() < 50, (a, b, k)
        assert np.degrees(fk.phi_rad).max() < 45, (a, b, k)
    np.testing.assert_array_equal(posed(0, 0).reference(10.0).human, get_protocol("angle_compensation").reference(10.0).human)


def c4_at(q1_mm: float, q2_mm: float, k: float, seed: int) -> dict[str, float]:
    """C4's figures (deg, 1) of one run at 40 ft, from the validator's verdicts."""
    from mrlab.sim import simulate
    from mrlab.validate import load_spec, validate_run

    run = simulate(posed(q1_mm, q2_mm, k), tubing_length_m=40 * FT_M, seed=seed)
    v = {x.check_id: x for x in validate_run(run, load_spec()).verdicts}
    out: dict[str, float] = {}
    for ax in ("theta", "phi"):
        d = v[f"angle_compensation.{ax}_improvement"].details
        out[f"{ax}_ol"] = math.degrees(d["open_rms_rad"])
        out[f"{ax}_ol_mean"] = math.degrees(d["open_mean_rad"])
        out[f"{ax}_cl"] = math.degrees(d["closed_rms_rad"])
        out[f"{ax}_imp"] = float(v[f"angle_compensation.{ax}_improvement"].value)
    out["ratio"] = out["theta_ol"] / out["phi_ol"]
    return out


@pytest.mark.slow
def test_pose_sweep_sets_the_ratio_not_the_magnitude():
    rows = {}
    for a, b, k in POSES:
        runs = [c4_at(a, b, k, s) for s in (0, 1, 2)]
        rows[(a, b, k)] = {key: (min(r[key] for r in runs), max(r[key] for r in runs)) for key in runs[0]}
        r = rows[(a, b, k)]
        print(f"| {a}, {b} | {k:g} | " + " | ".join(f"{r[key][0]:.2f}-{r[key][1]:.2f}" for key in (
            "ratio", "theta_ol", "phi_ol", "phi_ol_mean", "theta_cl", "phi_cl", "theta_imp", "phi_imp")) + " |")
    mid = [sum(rows[(c, c, 1.0)]["ratio"]) / 2 for c in DIAGONAL_MM]
    assert all(x > y for x, y in zip(mid, mid[1:])), mid  # the ratio falls as the pose tilts the needle
    assert mid[0] > 5.0 and min(rows[(35, 35, 1.0)]["ratio"]) < 1.9  # 5.6-6.0 at mid-stroke; near 1.74 at 35 mm
    for (a, b, k), r in rows.items():
        if r["ratio"][0] < 2.2:  # the poses near the paper's ratio: every rms about half the paper's
            for key, paper in PAPER.items():
                assert r[key][1] < 0.7 * paper, (a, b, k, key, r[key])
        assert r["phi_ol"][1] < 0.7 * PAPER["phi_ol"], (a, b, k)  # no pose reaches phi's open-loop size
