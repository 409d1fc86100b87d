"""Angle compensation (C3, C4), kinematic consistency and limits, with a stand-in linear
kinematics (known answers independent of the real geometry)."""

import types

import numpy as np
import pytest
import vruns as runs
from vruns import verdicts_of

from mrlab.validate import validate_run

DEG = np.pi / 180


@pytest.fixture
def linear_kinematics(monkeypatch):
    """Give the angle checks runs.LinearFK in place of the robot's kinematics for the
    duration of a test (the names `mrlab.validate.checks.fk` imported from mrlab.kinematics)."""
    from mrlab.validate.checks import fk

    def forward(q1_m, q2_m, **_):
        th, ph = runs.LinearFK.theta_phi(np.asarray(q1_m), np.asarray(q2_m))
        return types.SimpleNamespace(theta_rad=th, phi_rad=ph)

    def axis_from_angles(theta, phi):
        st, ct, sp = np.sin(theta), np.cos(theta), np.sin(phi)
        return np.stack([st * sp, -ct * sp, np.cos(phi)], axis=-1)

    def sagittal_axial(d):
        return np.arctan2(d[..., 0], -d[..., 2]), np.arctan2(d[..., 1], -d[..., 2])

    monkeypatch.setattr(fk, "forward", forward)
    monkeypatch.setattr(fk, "axis_from_angles", axis_from_angles)
    monkeypatch.setattr(fk, "sagittal_axial", sagittal_axial)
    # mid-stroke at 0: q goes to forward unchanged
    monkeypatch.setattr(fk, "absolute_stroke", lambda q, geometry=None: np.asarray(q, dtype=float))


def test_compensation_recovers_the_c4_table(spec, linear_kinematics):
    g = verdicts_of(validate_run(runs.angle_comp_run(), spec), "angle_compensation")
    d = g["theta_rms_closed"].details
    # sinusoidal errors over ~whole periods: rms within 2 % of the table
    assert d["open_rms_rad"] == pytest.approx(3.81 * DEG, rel=0.02)
    assert d["closed_rms_rad"] == pytest.approx(2.95 * DEG, rel=0.02)
    assert g["phi_rms_closed"].value == pytest.approx(1.17 * DEG, rel=0.02)
    assert g["theta_improvement"].value == pytest.approx(1 - 2.95 / 3.81, abs=0.02)
    assert g["phi_improvement"].value == pytest.approx(1 - 1.17 / 2.19, abs=0.02)
    assert d["switch_t_s"] == pytest.approx(57.0, abs=1e-3) and d["switch_source"] == "ctrl_angle_feedback"
    assert {v.status for v in g.values()} == {"pass"}
    assert g["theta_rms_closed"].window_start_s == pytest.approx(58.0, abs=1e-3)  # + settle_s


def test_compensation_that_worsens_fails(spec, linear_kinematics):
    g = verdicts_of(validate_run(runs.angle_comp_run(ol_deg=(2.0, 1.0), cl_deg=(4.0, 2.0)), spec), "angle_compensation")
    assert g["theta_improvement"].status == g["phi_improvement"].status == "fail"
    assert g["theta_improvement"].value == pytest.approx(-1.0, abs=0.05)
    assert g["theta_rms_closed"].status == g["phi_rms_closed"].status == "fail"


def test_compensation_switch_from_metadata_or_inconclusive(spec, linear_kinematics):
    run = runs.angle_comp_run(signal=False)
    g = verdicts_of(validate_run(run, spec), "angle_compensation")
    assert all(v.status == "inconclusive" and "switch time unknown" in v.reason for v in g.values())
    run.metadata["angle_feedback_on_s"] = "57"
    g = verdicts_of(validate_run(run, spec), "angle_compensation")
    assert g["theta_improvement"].status == "pass"
    assert g["theta_improvement"].details["switch_source"] == "metadata angle_feedback_on_s"


def test_kinematic_consistency(spec, linear_kinematics):
    g = verdicts_of(validate_run(runs.kinematic_run(noise_deg=0.2), spec), "kinematics")
    assert g["theta_residual"].value == pytest.approx(0.2 * DEG, rel=0.1)  # rms of the added noise
    assert g["imu_lag"].value == pytest.approx(0.0, abs=0.003)
    assert {v.status for v in g.values()} == {"pass"}


def test_kinematic_offset_and_lag_fail(spec, linear_kinematics):
    off = verdicts_of(validate_run(runs.kinematic_run(offset_deg=3.0), spec), "kinematics")
    assert off["theta_residual"].status == "fail" and off["phi_residual"].status == "pass"
    assert off["theta_residual"].value == pytest.approx(3.0 * DEG, rel=0.05)
    late = verdicts_of(validate_run(runs.kinematic_run(imu_delay_s=0.05, noise_deg=0.05), spec), "kinematics")
    assert late["imu_lag"].value == pytest.approx(0.05, abs=0.003)  # within a third of an IMU sample
    assert late["imu_lag"].status == "fail"


def test_limits(spec, linear_kinematics):
    ok = verdicts_of(validate_run(runs.kinematic_run(), spec), "limits")
    assert ok["stroke"].status == "pass" and ok["stroke"].value == pytest.approx(0.004, rel=1e-3)
    assert ok["sagittal_range"].status == "pass" and ok["axial_range"].status == "pass"
    assert ok["line_pressure"].status == "not_applicable" and "line1" in ok["line_pressure"].reason
    far = verdicts_of(validate_run(runs.kinematic_run(stroke_m=0.06), spec), "limits")
    assert far["stroke"].status == "fail" and far["stroke"].threshold == pytest.approx(0.054)
    tilted = runs.kinematic_run()
    tilted.topics["/needle/imu"].columns["phi_rad"] += 0.9  # elevation ~1.2 rad: axial ~ 69 deg > 50 deg
    lim = verdicts_of(validate_run(tilted, spec), "limits")
    assert lim["axial_range"].status == "fail" and lim["axial_range"].threshold == pytest.approx(0.872665)
    assert lim["axial_range"].value == pytest.approx(1.2 + 5 * 0.0032, abs=0.02)


def test_line_pressure_rating(spec):
    from mrlab.signals import RunSignals
    from mrlab.units import PSI_PA

    t = np.arange(0, 5, 1e-3)
    run = RunSignals.from_flat(t, {"line1": 120 * PSI_PA * np.sin(t), "line2": 0 * t})
    v = verdicts_of(validate_run(run, spec, kind="free"), "limits")["line_pressure"]
    assert v.status == "fail" and v.value == pytest.approx(120 * PSI_PA, rel=1e-4)
    assert v.window_start_s == pytest.approx(np.pi / 2, abs=1e-3)
