"""Sensor models: inline line pressures, master encoders, slave position, needle load
cell, operator force, and the needle IMU (angles from the kinematics, at 100 Hz, with
noise and a per-run bias). Vectorised over a block of samples; `measure_one` for the
real-time stepping path."""

from __future__ import annotations

import numpy as np

from mrlab.kinematics import forward, stroke_limits
from mrlab.sim import kernel as K
from mrlab.sim.params import SimParams

_STROKE = stroke_limits()
STROKE_MID_M = 0.5 * (_STROKE[0] + _STROKE[1])  # slave q is measured from mid-stroke (schema)


def rotation_to_quaternion(r: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions (w, x, y, z), w >= 0."""
    m00, m11, m22 = r[..., 0, 0], r[..., 1, 1], r[..., 2, 2]
    w = np.sqrt(np.maximum(0.0, 1 + m00 + m11 + m22)) / 2
    x = np.copysign(np.sqrt(np.maximum(0.0, 1 + m00 - m11 - m22)) / 2, r[..., 2, 1] - r[..., 1, 2])
    y = np.copysign(np.sqrt(np.maximum(0.0, 1 - m00 + m11 - m22)) / 2, r[..., 0, 2] - r[..., 2, 0])
    z = np.copysign(np.sqrt(np.maximum(0.0, 1 - m00 - m11 + m22)) / 2, r[..., 1, 0] - r[..., 0, 1])
    q = np.stack([w, x, y, z], axis=-1)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def needle_pose(slave_q1_m: np.ndarray, slave_q2_m: np.ndarray) -> dict[str, np.ndarray]:
    """True needle angles and orientation quaternion from slave displacements (mid-stroke
    origin) through the forward kinematics."""
    fk = forward(STROKE_MID_M + np.asarray(slave_q1_m), STROKE_MID_M + np.asarray(slave_q2_m))
    q = rotation_to_quaternion(fk.rotation())
    return {
        "imu_qw": q[..., 0], "imu_qx": q[..., 1], "imu_qy": q[..., 2], "imu_qz": q[..., 3],
        "imu_theta": fk.theta_rad, "imu_phi": fk.phi_rad,
    }


class AngleMap:
    """Needle (theta, phi) from slave displacements by bilinear interpolation of the FK on
    a 0.5 mm grid over the stroke: ~1e-5 rad from the exact FK, ~100x faster for the
    one-sample-at-a-time reads of a closed loop."""

    def __init__(self, step_m: float = 5e-4) -> None:
        lo, hi = _STROKE[0] - STROKE_MID_M, _STROKE[1] - STROKE_MID_M
        self.lo, self.step = lo, step_m
        self.n = int(np.ceil((hi - lo) / step_m)) + 1
        g = lo + step_m * np.arange(self.n)
        fk = forward(STROKE_MID_M + g[:, None], STROKE_MID_M + g[None, :])
        self.theta = fk.theta_rad
        self.phi = fk.phi_rad

    def __call__(self, q1_m: float, q2_m: float) -> tuple[float, float]:
        u = min(max((q1_m - self.lo) / self.step, 0.0), self.n - 1.000001)
        v = min(max((q2_m - self.lo) / self.step, 0.0), self.n - 1.000001)
        i, j = int(u), int(v)
        a, b = u - i, v - j
        out = []
        for tab in (self.theta, self.phi):
            out.append((1 - a) * ((1 - b) * tab[i, j] + b * tab[i, j + 1]) + a * ((1 - b) * tab[i + 1, j] + b * tab[i + 1, j + 1]))
        return out[0], out[1]


class SensorModel:
    """Noise, quantisation and the IMU's rate and bias for one run (seeded by `rng`)."""

    def __init__(self, params: SimParams, rng: np.random.Generator) -> None:
        s = params["sensors"]
        self.pressure_noise_pa = s["pressure_noise_pa"]
        self.encoder_m = s["encoder_resolution_m"]
        self.slave_noise_m = s["slave_position_noise_m"]
        self.force_noise_n = s["force_noise_n"]
        self.imu_rate_hz = s["imu_rate_hz"]
        self.imu_noise_rad = s["imu_noise_rad"]
        if not self.imu_rate_hz > 0:
            raise ValueError(f"params: sensors.imu_rate_hz must be > 0, got {self.imu_rate_hz}")
        self.imu_bias_rad = rng.uniform(-s["imu_bias_rad"], s["imu_bias_rad"], 2)
        self.rng = np.random.default_rng(rng.integers(2**63))
        self._imu_last: dict[str, float] | None = None
        self._imu_next_s = 0.0

    def imu_angles(self, angle_map: "AngleMap", q1_m: float, q2_m: float) -> tuple[float, float]:
        """One IMU (theta, phi) reading for a closed loop: FK map + bias + noise."""
        th, ph = angle_map(q1_m, q2_m)
        g = self.rng.standard_normal(2)
        return th + self.imu_bias_rad[0] + self.imu_noise_rad * g[0], ph + self.imu_bias_rad[1] + self.imu_noise_rad * g[1]

    def _quant(self, x: np.ndarray) -> np.ndarray:
        return np.round(x / self.encoder_m) * self.encoder_m if self.encoder_m > 0 else x

    def measure(self, out: np.ndarray) -> dict[str, np.ndarray]:
        """Every non-IMU reading of a block `out` (n, 3, NO) of kernel outputs."""
        n = out.shape[0]
        g = self.rng.standard_normal((n, 8))
        cols: dict[str, np.ndarray] = {}
        for i, ax in enumerate(("q1", "q2", "z")):
            cols[f"slave_{ax}"] = out[:, i, K.O_XS] + self.slave_noise_m * g[:, i]
            cols[f"master_{ax}"] = self._quant(out[:, i, K.O_XH])
            cols[f"motor_{ax}"] = self._quant(out[:, i, K.O_XM])
            cols[f"line{i + 1}"] = out[:, i, K.O_PM] + self.pressure_noise_pa * g[:, 3 + i]
        cols["needle_force"] = out[:, 2, K.O_FLOAD] + self.force_noise_n * g[:, 6]
        cols["needle_deflection"] = out[:, 2, K.O_DEFL].copy()
        cols["master_force"] = out[:, 2, K.O_FH] + self.force_noise_n * g[:, 7]
        return cols

    def imu(self, q1_m: np.ndarray, q2_m: np.ndarray) -> dict[str, np.ndarray]:
        """IMU readings at the given true slave displacements: FK + bias + noise."""
        pose = needle_pose(q1_m, q2_m)
        shape = np.shape(pose["imu_theta"])
        pose["imu_theta"] = pose["imu_theta"] + self.imu_bias_rad[0] + self.imu_noise_rad * self.rng.standard_normal(shape)
        pose["imu_phi"] = pose["imu_phi"] + self.imu_bias_rad[1] + self.imu_noise_rad * self.rng.standard_normal(shape)
        return pose

    def imu_times(self, t_s: np.ndarray) -> np.ndarray:
        """Indices of the output samples at which the IMU produces a reading."""
        tick = np.floor(np.asarray(t_s) * self.imu_rate_hz + 1e-9)
        return np.flatnonzero(np.diff(np.r_[-1.0, tick]) > 0)

    def measure_one(self, t_s: float, out_row: np.ndarray) -> dict:
        """One cycle's readings (scalars) incl. the IMU, which updates at its own rate."""
        cols = self.measure(out_row[None])
        vals = {k: float(v[0]) for k, v in cols.items()}
        fresh = t_s + 1e-12 >= self._imu_next_s or self._imu_last is None
        if fresh:
            pose = self.imu(out_row[0, K.O_XS], out_row[1, K.O_XS])
            self._imu_last = {k: float(v) for k, v in pose.items()}
            self._imu_next_s = (np.floor(t_s * self.imu_rate_hz + 1e-9) + 1) / self.imu_rate_hz
        vals.update(self._imu_last)
        vals["imu_fresh"] = bool(fresh)
        return vals
