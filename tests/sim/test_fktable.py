"""The one FK lookup table and the IMU model built on it: accuracy against the exact
kinematics, and IMU error sources that a kinematic residual check can see."""

from __future__ import annotations

import numpy as np
import pytest

from mrlab.kinematics import absolute_stroke, displacement_from_mid, jacobian, stroke_limits
from mrlab.sim import Command, Robot, load_parameters, simulate
from mrlab.sim.fktable import fk_table
from mrlab.sim.sensors import SensorModel, needle_pose
from mrlab.validate import load_spec, validate_run


@pytest.fixture(scope="module")
def table():
    return fk_table()


def test_table_spans_the_stroke(table):
    lo, hi = (displacement_from_mid(v) for v in stroke_limits())
    assert table.lo == lo and table.lo + table.step * (table.n - 1) >= hi - 1e-12


def test_table_agrees_with_the_exact_fk(table):
    """Bilinear on a 0.5 mm grid: phi and the quaternion within 1e-5 over the strokes; the
    azimuth within 2e-4 rad (ill-posed near phi = 0), far below the IMU noise of 1.5e-3 rad.
    Scalar and vectorised lookups are the same numbers."""
    q = np.random.default_rng(3).uniform(-0.052, 0.052, (500, 2))
    ref = needle_pose(q[:, 0], q[:, 1])
    got = np.array([table.pose(a, b) for a, b in q])
    np.testing.assert_allclose(table.poses(q[:, 0], q[:, 1]), got, atol=1e-12)
    for k, name in enumerate(("imu_qw", "imu_qx", "imu_qy", "imu_qz")):
        np.testing.assert_allclose(got[:, k], ref[name], atol=1e-5)
    np.testing.assert_allclose(got[:, 5], ref["imu_phi"], atol=1e-5)
    dth = np.angle(np.exp(1j * (got[:, 4] - ref["imu_theta"])))
    assert np.max(np.abs(dth)) < 2e-4


def test_table_jacobian_is_the_kinematics_jacobian(table):
    """The tabulated J (1 mm grid) against `mrlab.kinematics.jacobian`: within 1 % of |J|
    on 95 % of the stroke box (the theta row grows without bound near phi = 0)."""
    q = np.random.default_rng(4).uniform(-0.05, 0.05, (300, 2))
    exact = jacobian(absolute_stroke(q[:, 0]), absolute_stroke(q[:, 1]))
    got = np.array([table.angles_and_jacobian(a, b)[1] for a, b in q])
    rel = np.abs(got - exact).max(axis=(1, 2)) / np.abs(exact).max(axis=(1, 2))
    assert np.quantile(rel, 0.95) < 0.01


def test_imu_mount_offset_is_a_configuration_dependent_error(table):
    """With noise and bias off, the IMU differs from the FK only by its mounting offset:
    zero offset -> exact table angles; an offset -> an error that changes with the pose
    (not a constant a bias estimate would remove)."""
    q1 = np.linspace(-0.04, 0.04, 50)
    q2 = -q1
    quiet = load_parameters(sensors_imu_noise_rad=0.0, sensors_imu_bias_rad=0.0)
    exact = SensorModel(quiet.replace(sensors_imu_mount_x_rad=0.0, sensors_imu_mount_y_rad=0.0),
                        np.random.default_rng(0), table).imu(q1, q2)
    np.testing.assert_allclose(exact["imu_phi"], table.poses(q1, q2)[:, 5], atol=1e-12)
    off = SensorModel(quiet.replace(sensors_imu_mount_x_rad=0.02, sensors_imu_mount_y_rad=0.0),
                      np.random.default_rng(0), table).imu(q1, q2)
    e = off["imu_phi"] - exact["imu_phi"]
    assert 0.003 < np.max(np.abs(e)) <= 0.0201
    assert np.ptp(e) > 0.002  # pose dependent


def test_kinematic_residual_check_sees_a_bad_imu_mount():
    """The residual checks (IMU vs FK of the slave) pass the nominal simulated IMU and
    fail one mounted 3 deg off: they measure the IMU, not the FK against itself."""
    spec = load_spec()

    def status(params):
        run = simulate("trapezoid", params=params, seed=2)
        res = {v.to_dict()["check_id"]: v.to_dict() for v in validate_run(run, spec).verdicts}
        return res["kinematics.theta_residual"], res["kinematics.phi_residual"]

    p = load_parameters()
    for v in status(p):
        assert v["status"] == "pass" and v["value"] > 1e-3, v  # bias + mount + noise: not zero
    for v in status(p.replace(sensors_imu_mount_y_rad=np.radians(3.0))):
        assert v["status"] == "fail", v


def test_robot_step_and_blocks_read_the_same_imu():
    """The per-cycle path (Robot.step) and the block path give the same IMU reading."""
    r = Robot(load_parameters(sensors_imu_noise_rad=0.0, sensors_slave_position_noise_m=0.0), tubing_length_m=6.0, seed=5)
    s = r.step(1e-3, Command(human=(0.002, 0.0, 0.0)))
    blk = r.sensors.imu(np.array([s.slave_q1]), np.array([s.slave_q2]))
    for name in ("imu_qw", "imu_qx", "imu_qy", "imu_qz", "imu_theta", "imu_phi"):
        assert float(blk[name][0]) == pytest.approx(getattr(s, name), abs=1e-12), name
