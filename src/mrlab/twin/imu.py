"""The IMU's offsets from a run: mounting rotation (x, y) and per-run angle bias (theta,
phi), fitted jointly by least squares of the IMU's angles against the simulator's IMU
model (`sim.sensors.imu_reading`) applied to the forward kinematics of the measured slave
positions. No simulation needed: cheap. When the needle's orientation barely varies the
mount and the bias cannot be told apart: the mount is then reported unidentifiable.

Intervals: block sandwich over 2 s blocks, raised to at least the white-noise variance
(`lm.block_sandwich`). On model-correct runs the residual is the IMU's white noise plus a
little slave-position noise through the kinematics (lag-1..50 autocorrelation < 0.05), so
1.96 se is honest: `twin.coverage.imu_calibration` measures it (docs/accuracy-twin.md)."""

from __future__ import annotations

import math

import numpy as np

from mrlab.signals import RunSignals
from mrlab.sim.parameters import parameter_info
from mrlab.sim.sensors import imu_reading, mount_quaternion, needle_pose
from mrlab.twin.lm import Z95, block_sandwich, fd_jacobian, levenberg_marquardt

NAMES = ("sensors_imu_mount_x_rad", "sensors_imu_mount_y_rad", "sensor_imu_theta_bias_rad", "sensor_imu_phi_bias_rad")
BLOCK_S = 2.0


def fit_imu(run: RunSignals) -> list[dict]:
    """Estimates (name, value, lo, hi, se, identifiable, reason) of the IMU offsets; [] when
    the run lacks the IMU angles or the slave q1/q2."""
    need = ("imu_theta", "imu_phi", "slave_q1", "slave_q2")
    if not all(run.has(n) for n in need):
        return []
    t, th = run.signal("imu_theta")
    _, ph = run.signal("imu_phi")
    t1, q1 = run.signal("slave_q1")
    t2, q2 = run.signal("slave_q2")
    if t.size < 20:
        return []
    pose = needle_pose(np.interp(t, t1, q1), np.interp(t, t2, q2))
    w, x, y, z = (pose[k] for k in ("imu_qw", "imu_qx", "imu_qy", "imu_qz"))
    noise = max(1e-5, float(np.std(np.diff(th))) / math.sqrt(2.0))

    def resid(u: np.ndarray) -> np.ndarray:
        out = imu_reading(w, x, y, z, mount_quaternion(u[0], u[1]), (u[2], u[3]), 0.0, 0.0)
        return np.concatenate([out[4] - th, out[5] - ph]) / noise

    u0 = np.zeros(4)
    res = levenberg_marquardt(resid, u0, step=np.full(4, 1e-5), lower=np.full(4, -0.2), upper=np.full(4, 0.2),
                              max_iter=30, rtol=1e-10, xtol=1e-9)
    jac = fd_jacobian(resid, res.x, res.residual, np.full(4, 1e-5))
    n = t.size
    order = np.arange(2 * n).reshape(2, n).T.ravel()  # time-major: both angles of a tick in one block
    block = max(2, int(round(2 * BLOCK_S * n / max(t[-1] - t[0], 1e-9))))
    cov = block_sandwich(jac[order], res.residual[order], block)
    info = parameter_info()
    out = []
    for k, name in enumerate(NAMES):
        v = float(res.x[k])
        se = math.sqrt(max(float(cov[k, k]), 0.0))
        src = name if name in info else "sensors_imu_bias_rad"
        scale = abs(info[src].value) + info[src].tolerance  # the parameter's plausible size
        ok = Z95 * se <= scale and math.isfinite(se)
        out.append({"name": name, "value": v if ok else None, "lo": v - Z95 * se if ok else None,
                    "hi": v + Z95 * se if ok else None, "se": se if ok else None, "identifiable": ok,
                    "reason": "" if ok else (f"not identifiable from this run: its 95 % interval (+-{Z95 * se:.3g} rad) "
                                             f"exceeds the parameter's plausible size ({scale:.3g} rad): the needle's "
                                             "orientation varies too little to tell mount from bias")})
    return out
