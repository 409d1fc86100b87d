"""Sensor models: inline line pressures, master encoders, slave position, needle load
cell, operator force, and the needle IMU (angles from the kinematics, at 100 Hz, with
noise and a per-run bias). Vectorised over a block of samples; `measure_one` for the
real-time stepping path."""

from __future__ import annotations

import math

import numpy as np

from mrlab.kinematics import displacement_from_mid, forward_from_mid, stroke_limits
from mrlab.sim import kernel as K
from mrlab.sim.parameters import SimParameters

_STROKE = stroke_limits()
_KEYS = tuple((f"slave_{a}", f"master_{a}", f"motor_{a}", f"line{i + 1}") for i, a in enumerate(("q1", "q2", "z")))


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
    fk = forward_from_mid(slave_q1_m, slave_q2_m)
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
        lo, hi = displacement_from_mid(_STROKE[0]), displacement_from_mid(_STROKE[1])
        self.lo, self.step = lo, step_m
        self.n = int(np.ceil((hi - lo) / step_m)) + 1
        g = lo + step_m * np.arange(self.n)
        fk = forward_from_mid(g[:, None], g[None, :])
        quat = rotation_to_quaternion(fk.rotation())
        # tables as nested lists: scalar indexing of lists is several times faster than numpy's
        self.tables = [t.tolist() for t in (fk.theta_rad, fk.phi_rad, quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3])]

    def _interp(self, q1_m: float, q2_m: float, which: range) -> list[float]:
        u = min(max((q1_m - self.lo) / self.step, 0.0), self.n - 1.000001)
        v = min(max((q2_m - self.lo) / self.step, 0.0), self.n - 1.000001)
        i, j = int(u), int(v)
        a, b = u - i, v - j
        out = []
        for w in which:
            tab = self.tables[w]
            r0, r1 = tab[i], tab[i + 1]
            out.append((1 - a) * ((1 - b) * r0[j] + b * r0[j + 1]) + a * ((1 - b) * r1[j] + b * r1[j + 1]))
        return out

    def __call__(self, q1_m: float, q2_m: float) -> tuple[float, float]:
        th, ph = self._interp(q1_m, q2_m, range(2))
        return th, ph

    def pose(self, q1_m: float, q2_m: float) -> dict[str, float]:
        """theta, phi and the (renormalised) quaternion at one configuration."""
        th, ph, w, x, y, z = self._interp(q1_m, q2_m, range(6))
        nrm = math.sqrt(w * w + x * x + y * y + z * z)
        return {"imu_qw": w / nrm, "imu_qx": x / nrm, "imu_qy": y / nrm, "imu_qz": z / nrm, "imu_theta": th, "imu_phi": ph}


class SensorModel:
    """Noise, quantisation and the IMU's rate and bias for one run (seeded by `rng`)."""

    def __init__(self, params: SimParameters, rng: np.random.Generator) -> None:
        s = params["sensors"]
        self.pressure_noise_pa = s["pressure_noise_pa"]
        self.encoder_m = s["encoder_resolution_m"]
        self.slave_noise_m = s["slave_position_noise_m"]
        self.force_noise_n = s["force_noise_n"]
        self.imu_rate_hz = s["imu_rate_hz"]
        self.imu_noise_rad = s["imu_noise_rad"]
        if not self.imu_rate_hz > 0:
            raise ValueError(f"params: sensors.imu_rate_hz must be > 0, got {self.imu_rate_hz}")
        self.imu_bias_rad = [float(b) for b in rng.uniform(-s["imu_bias_rad"], s["imu_bias_rad"], 2)]
        self.rng = np.random.default_rng(rng.integers(2**63))
        self._imu_last: dict[str, float] | None = None
        self._map: AngleMap | None = None
        self._imu_next_s = 0.0

    def imu_angles(self, angle_map: AngleMap, q1_m: float, q2_m: float) -> tuple[float, float]:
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
        """One cycle's readings (Python floats) incl. the IMU, which updates at its own
        rate; scalar code (the real-time path: tens of microseconds per cycle)."""
        o = out_row.tolist()
        g = self.rng.standard_normal(10).tolist()
        q = self.encoder_m
        vals: dict = {}
        for i, (sk, mk, ok, lk) in enumerate(_KEYS):
            r = o[i]
            vals[sk] = r[K.O_XS] + self.slave_noise_m * g[i]
            vals[mk] = round(r[K.O_XH] / q) * q if q > 0 else r[K.O_XH]
            vals[ok] = round(r[K.O_XM] / q) * q if q > 0 else r[K.O_XM]
            vals[lk] = r[K.O_PM] + self.pressure_noise_pa * g[3 + i]
        vals["needle_force"] = o[2][K.O_FLOAD] + self.force_noise_n * g[6]
        vals["needle_deflection"] = o[2][K.O_DEFL]
        vals["master_force"] = o[2][K.O_FH] + self.force_noise_n * g[7]
        fresh = self._imu_last is None or t_s + 1e-12 >= self._imu_next_s
        if fresh:
            if self._map is None:
                self._map = AngleMap()
            pose = self._map.pose(o[0][K.O_XS], o[1][K.O_XS])
            pose["imu_theta"] += self.imu_bias_rad[0] + self.imu_noise_rad * g[8]
            pose["imu_phi"] += self.imu_bias_rad[1] + self.imu_noise_rad * g[9]
            self._imu_last = pose
            self._imu_next_s = (math.floor(t_s * self.imu_rate_hz + 1e-9) + 1) / self.imu_rate_hz
        vals.update(self._imu_last)
        vals["imu_fresh"] = bool(fresh)
        return vals
