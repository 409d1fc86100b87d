"""Angle checks through the real mrlab.kinematics: the spec's G2/G9 figures agree with
the geometry, and IMU = FK(slave) passes only with the mid-stroke convention."""

import numpy as np
import pytest
from vruns import verdicts_of

from mrlab.signals import RunSignals
from mrlab.validate import validate_run
from mrlab.validate.checks.fk import gravity_angles

kin = pytest.importorskip("mrlab.kinematics")


def test_spec_limits_agree_with_the_geometry(spec):
    lim = spec.groups["limits"].rules
    g9 = kin.angle_limits()
    assert (lim["sagittal_range"].lo, lim["sagittal_range"].hi) == pytest.approx(g9["sagittal"], abs=1e-5)
    assert (lim["axial_range"].lo, lim["axial_range"].hi) == pytest.approx(g9["axial"], abs=1e-5)
    lo, hi = kin.stroke_limits()
    assert (hi - lo) / 2 <= lim["stroke"].hi  # the usable stroke lies within the G2 rails


def _run(noise_rad=0.002, seed=0):
    """Slave q (mid-stroke origin, 1 kHz); IMU (100 Hz) = real FK of the absolute strokes + noise."""
    lo, hi = kin.stroke_limits()
    mid = (lo + hi) / 2
    t1 = np.arange(0, 20, 1e-3)
    q1 = 0.02 * np.sin(2 * np.pi * 0.2 * t1)
    q2 = 0.015 * np.sin(2 * np.pi * 0.13 * t1 + 0.5)
    t2 = t1[::10]
    fk = kin.forward(mid + q1[::10], mid + q2[::10])
    rng = np.random.default_rng(seed)
    a = RunSignals.from_flat(t1, {"slave_q1": q1, "slave_q2": q2})
    b = RunSignals.from_flat(t2, {"imu_theta": fk.theta_rad + rng.normal(0, noise_rad, t2.size),
                                  "imu_phi": fk.phi_rad + rng.normal(0, noise_rad, t2.size)})
    return RunSignals(topics={**a.topics, **b.topics}, metadata={"kind": "free"})


def test_imu_matches_real_fk_of_slave(spec):
    g = verdicts_of(validate_run(_run(), spec), "kinematics")
    assert g["theta_residual"].value == pytest.approx(0.002, rel=0.1)  # the IMU noise, no model error
    assert g["phi_residual"].value == pytest.approx(0.002, rel=0.1)
    assert g["imu_lag"].value == pytest.approx(0.0, abs=0.002)
    assert {v.status for v in g.values()} == {"pass"}
    lim = verdicts_of(validate_run(_run(), spec), "limits")
    assert lim["sagittal_range"].status == lim["axial_range"].status == "pass"


def test_q_convention_mismatch_fails(spec):
    # IMU computed from q taken as absolute strokes (no mid-stroke offset): far off
    lo, hi = kin.stroke_limits()
    mid = (lo + hi) / 2
    t1 = np.arange(0, 20, 1e-3)
    q1 = mid + 0.02 * np.sin(2 * np.pi * 0.2 * t1)  # logged as if absolute
    q2 = mid + 0.015 * np.sin(2 * np.pi * 0.13 * t1 + 0.5)
    fk = kin.forward(q1[::10], q2[::10])
    a = RunSignals.from_flat(t1, {"slave_q1": q1 - 0.03, "slave_q2": q2 - 0.03})  # a 24 mm offset error
    b = RunSignals.from_flat(t1[::10], {"imu_theta": fk.theta_rad, "imu_phi": fk.phi_rad})
    run = RunSignals(topics={**a.topics, **b.topics}, metadata={"kind": "free"})
    g = verdicts_of(validate_run(run, spec), "kinematics")
    assert "fail" in (g["theta_residual"].status, g["phi_residual"].status)


def test_limits_read_the_imu_in_the_frame_and_zero_of_g9():
    """limits.sagittal_range/axial_range take the IMU's (theta, phi) (mount frame, phi = 0
    along the mount's z, theta the azimuth of the pivot->handle axis) to the needle *tip*
    direction w.r.t. gravity: over the whole stroke box this is exactly the FK's own tip
    direction, and it stays inside G9 (the arch's +-20 deg is extra axial range)."""
    g = np.linspace(-0.052, 0.052, 27)  # the stroke box, from mid-stroke
    q1, q2 = (a.ravel() for a in np.meshgrid(g, g))
    fk = kin.forward_from_mid(q1, q2)
    sag_fk, ax_fk = kin.sagittal_axial(fk.needle_dir)
    sag, ax = gravity_angles(fk.theta_rad, fk.phi_rad)
    np.testing.assert_allclose(sag, sag_fk, atol=1e-12)
    np.testing.assert_allclose(ax, ax_fk, atol=1e-12)
    lim = kin.angle_limits()
    assert lim["sagittal"][0] - 1e-3 <= sag.min() and sag.max() <= lim["sagittal"][1] + 1e-3
    assert lim["axial"][0] + np.radians(20) - 1e-3 <= ax.min() and ax.max() <= lim["axial"][1] - np.radians(20) + 1e-3
