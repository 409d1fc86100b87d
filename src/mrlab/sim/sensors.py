"""The sensor model, one definition for every path (batch blocks, `Robot.step`, the device
adapter): inline line pressures, master encoders, slave position, needle load cell,
operator force, and the needle IMU.

The reading formulas (`readings`, `imu_reading`) are plain arithmetic, so the same code
runs on (n,) arrays for a block and on floats for one cycle. The IMU has its own error
sources, so a kinematic residual check (IMU vs FK of the slave) measures something: a
mounting offset (a fixed rotation between the IMU and the needle, from the parameter
file: a configuration-dependent angle error), a per-run bias and white noise; it reads
at its own rate (100 Hz, C3) from the FK table (`mrlab.sim.fktable`)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mrlab.kinematics import forward_from_mid
from mrlab.sim import kernel as K
from mrlab.sim.fktable import FKTable, fk_table, quaternion_angles, rotation_to_quaternion
from mrlab.sim.parameters import SimParameters

AXES = ("q1", "q2", "z")
N_NOISE = 10  # standard normal draws per sample: slave x3, line x3, needle force, master force, imu theta, phi
_KEYS = tuple((f"slave_{a}", f"master_{a}", f"motor_{a}", f"line{i + 1}") for i, a in enumerate(AXES))
IMU_FIELDS = ("imu_qw", "imu_qx", "imu_qy", "imu_qz", "imu_theta", "imu_phi")


def needle_pose(slave_q1_m: np.ndarray, slave_q2_m: np.ndarray) -> dict[str, np.ndarray]:
    """True needle angles and orientation quaternion from slave displacements (mid-stroke
    origin) through the exact forward kinematics (the reference the IMU is tested against)."""
    fk = forward_from_mid(slave_q1_m, slave_q2_m)
    q = rotation_to_quaternion(fk.rotation())
    return {
        "imu_qw": q[..., 0], "imu_qx": q[..., 1], "imu_qy": q[..., 2], "imu_qz": q[..., 3],
        "imu_theta": fk.theta_rad, "imu_phi": fk.phi_rad,
    }


def mount_quaternion(x_rad: float, y_rad: float) -> tuple[float, float, float, float]:
    """The IMU's mounting offset as a unit quaternion: rotations x_rad about the needle
    frame's x axis then y_rad about its y axis (both tilt the sensed needle axis)."""
    cx, sx = math.cos(x_rad / 2), math.sin(x_rad / 2)
    cy, sy = math.cos(y_rad / 2), math.sin(y_rad / 2)
    return cx * cy, sx * cy, cx * sy, sx * sy


_Value = float | NDArray[np.float64]  # one cycle's reading (a float) or a block's (an array)


@overload
def imu_reading(w: float, x: float, y: float, z: float, mount: tuple[float, float, float, float], bias: Sequence[float],
                n_theta: float, n_phi: float) -> tuple[float, float, float, float, float, float]: ...
@overload
def imu_reading(w: NDArray[np.float64], x: NDArray[np.float64], y: NDArray[np.float64], z: NDArray[np.float64], mount: tuple[float, float, float, float], bias: Sequence[float],
                n_theta: _Value, n_phi: _Value) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]: ...
def imu_reading(w: _Value, x: _Value, y: _Value, z: _Value, mount: tuple[float, float, float, float],
                bias: Sequence[float], n_theta: _Value, n_phi: _Value) -> tuple[_Value, ...]:
    """IMU output for needle quaternion(s) (w, x, y, z): orientation q * q_mount, and its
    axis angles plus bias and noise (floats or arrays alike)."""
    mw, mx, my, mz = mount
    qw = w * mw - x * mx - y * my - z * mz
    qx = w * mx + x * mw + y * mz - z * my
    qy = w * my - x * mz + y * mw + z * mx
    qz = w * mz + x * my - y * mx + z * mw
    th, ph = quaternion_angles(qw, qx, qy, qz)
    return qw, qx, qy, qz, th + bias[0] + n_theta, ph + bias[1] + n_phi


_Axes = tuple[float, float, float]


@overload
def readings(xs: _Axes, xh: _Axes, xm: _Axes, pm: _Axes, fload: float, defl: float, fh: float, g: Sequence[float],
             noise: tuple[float, float, float], enc_m: float) -> dict[str, float]: ...
@overload
def readings(xs: NDArray[np.float64], xh: NDArray[np.float64], xm: NDArray[np.float64], pm: NDArray[np.float64], fload: NDArray[np.float64], defl: NDArray[np.float64], fh: NDArray[np.float64], g: NDArray[np.float64],
             noise: tuple[float, float, float], enc_m: float) -> dict[str, NDArray[np.float64]]: ...
def readings(xs: _Axes | NDArray[np.float64], xh: _Axes | NDArray[np.float64], xm: _Axes | NDArray[np.float64], pm: _Axes | NDArray[np.float64], fload: _Value, defl: _Value,
             fh: _Value, g: Sequence[float] | NDArray[np.float64], noise: tuple[float, float, float],
             enc_m: float) -> Mapping[str, _Value]:
    """Every non-IMU reading from kernel outputs per axis (xs, xh, xm, pm: 3 entries each,
    floats or arrays), the z load, deflection and operator force, and unit normal draws g
    (N_NOISE entries). noise = (slave position m, pressure Pa, force N) rms."""
    sn, pn, fnz = noise
    rnd = round if isinstance(xh[0], float) else np.rint  # the same rounding, fast on floats
    out: dict[str, _Value] = {}
    for i, (ks, kh, km, kl) in enumerate(_KEYS):
        out[ks] = xs[i] + sn * g[i]
        out[kh] = rnd(xh[i] / enc_m) * enc_m if enc_m > 0 else xh[i]
        out[km] = rnd(xm[i] / enc_m) * enc_m if enc_m > 0 else xm[i]
        out[kl] = pm[i] + pn * g[3 + i]
    out["needle_force"] = fload + fnz * g[6]
    out["needle_deflection"] = defl
    out["master_force"] = fh + fnz * g[7]
    return out


def imu_tick(t_s: ArrayLike, rate_hz: float) -> NDArray[np.float64]:
    """The IMU sample index at time(s) t_s: a reading is produced when it changes."""
    return np.floor(np.asarray(t_s) * rate_hz + 1e-9)


class SensorModel:
    """Noise, quantisation, the IMU's rate, mounting offset and bias for one run (seeded by `rng`)."""

    def __init__(self, params: SimParameters, rng: np.random.Generator, table: FKTable | None = None) -> None:
        self.noise_levels = (params.sensors_slave_position_noise_m, params.sensors_pressure_noise_pa,
                             params.sensors_force_noise_n)  # fmt: skip
        self.encoder_m = params.sensors_encoder_resolution_m
        self.imu_rate_hz = params.sensors_imu_rate_hz
        self.imu_noise_rad = params.sensors_imu_noise_rad
        if not self.imu_rate_hz > 0:
            raise ValueError(f"parameters: sensors_imu_rate_hz must be > 0, got {self.imu_rate_hz}")
        b = params.sensors_imu_bias_rad
        self.imu_bias_rad = tuple(float(v) for v in rng.uniform(-b, b, 2))
        self.mount = mount_quaternion(params.sensors_imu_mount_x_rad, params.sensors_imu_mount_y_rad)
        self.rng = np.random.default_rng(rng.integers(2**63))
        self.table = table
        self._imu_last: dict[str, float] | None = None
        self._imu_tick = -1.0

    def _table(self) -> FKTable:
        if self.table is None:
            self.table = fk_table()
        return self.table

    def noise(self, n: int) -> np.ndarray:
        """(n, N_NOISE) standard normal draws from the run's stream."""
        return self.rng.standard_normal((n, N_NOISE))

    def measure(self, out: np.ndarray) -> dict[str, np.ndarray]:
        """Every non-IMU reading of a block `out` (n, 3, NO) of kernel outputs."""
        g = self.noise(out.shape[0]).T
        xs, xh, xm, pm = (out[:, :, f].T for f in (K.O_XS, K.O_XH, K.O_XM, K.O_PM))
        z = out[:, 2]
        return readings(xs, xh, xm, pm, z[:, K.O_FLOAD], z[:, K.O_DEFL].copy(), z[:, K.O_FH], g, self.noise_levels, self.encoder_m)

    def imu(self, q1_m: np.ndarray, q2_m: np.ndarray) -> dict[str, np.ndarray]:
        """IMU readings at the given true slave displacements (arrays)."""
        p = self._table().poses(q1_m, q2_m)
        g = self.imu_noise_rad * self.rng.standard_normal((2,) + p.shape[:-1])
        vals = imu_reading(p[..., 0], p[..., 1], p[..., 2], p[..., 3], self.mount, self.imu_bias_rad, g[0], g[1])
        return dict(zip(IMU_FIELDS, vals))

    def imu_times(self, t_s: np.ndarray) -> np.ndarray:
        """Indices of the output samples at which the IMU produces a reading."""
        tick = imu_tick(t_s, self.imu_rate_hz)
        return np.flatnonzero(np.diff(np.r_[-1.0, tick]) > 0)

    def measure_one(self, t_s: float, out_row: NDArray[np.float64], g: list[float] | None = None) -> dict[str, float]:
        """One cycle's readings (floats) incl. the IMU, which updates at its own rate and
        holds its last reading in between (`imu_fresh` says which). `g`: N_NOISE normal
        draws (default: drawn now)."""
        o = out_row.tolist()
        if g is None:
            g = self.rng.standard_normal(N_NOISE).tolist()
        o0, o1, o2 = o
        vals = readings((o0[K.O_XS], o1[K.O_XS], o2[K.O_XS]), (o0[K.O_XH], o1[K.O_XH], o2[K.O_XH]),
                        (o0[K.O_XM], o1[K.O_XM], o2[K.O_XM]), (o0[K.O_PM], o1[K.O_PM], o2[K.O_PM]),
                        o2[K.O_FLOAD], o2[K.O_DEFL], o2[K.O_FH], g, self.noise_levels, self.encoder_m)  # fmt: skip
        tick = math.floor(t_s * self.imu_rate_hz + 1e-9)
        fresh = self._imu_last is None or tick != self._imu_tick
        imu = self._imu_last
        if fresh or imu is None:
            w, x, y, z, _, _ = self._table().pose(o[0][K.O_XS], o[1][K.O_XS])
            nz = self.imu_noise_rad
            r = imu_reading(w, x, y, z, self.mount, self.imu_bias_rad, nz * g[8], nz * g[9])
            imu = self._imu_last = {k: float(v) for k, v in zip(IMU_FIELDS, r)}
            self._imu_tick = tick
        vals.update(imu)
        vals["imu_fresh"] = bool(fresh)
        return vals
