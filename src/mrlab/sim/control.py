"""The control laws, one definition each, used by live sessions (`devices.modes`) and by
the simulator's supervised runs alike: pure classes, no clock, no I/O.

- `PressureFaultMonitor`: the C2 fault detector: each watched line's pressure through
  the detector's first-order low-pass, |P_f| > sigma raises a latched fault.
- `AngleController`: the C3 SISO controller in the angle domain (PI per angle, with an
  anti-windup clamp).
- `AngleCompensation`: C3 as a whole: the PI on (reference - measured angle), its
  correction mapped to actuator displacements through T^-1 ~ IK, the inverse of the
  Jacobian at the intended pose (from the FK table, `mrlab.sim.fktable`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mrlab.sim.fktable import FKTable

# The inline pressure detector's low-pass (a transducer / anti-alias filter): it keeps the
# 150 Pa sensor noise and water-hammer spikes from faulting, and delays a ramp's crossing
# by ~1 / (2 pi f) = 3 ms.
FAULT_FILTER_HZ = 50.0


class PressureFaultMonitor:
    """Raises (and latches) a fault when any watched line's filtered |pressure| exceeds
    `sigma_pa`. The fault mask follows /controller/state: bit i = line i+1 over-pressure."""

    def __init__(self, sigma_pa: float, lines: tuple[int, ...] = (0, 1, 2), filter_hz: float = FAULT_FILTER_HZ) -> None:
        if not (np.isfinite(sigma_pa) and sigma_pa > 0):
            raise ValueError(f"sigma_pa must be a positive number, got {sigma_pa!r}")
        if not lines or any(i not in (0, 1, 2) for i in lines):
            raise ValueError(f"lines must be a non-empty subset of (0, 1, 2), got {lines!r}")
        if not (math.isfinite(filter_hz) and filter_hz > 0):
            raise ValueError(f"filter_hz must be a positive number, got {filter_hz!r}")
        self.sigma_pa = float(sigma_pa)
        self.lines = tuple(lines)
        self.filter_hz = float(filter_hz)
        self.fault_mask = 0
        self.filtered = [0.0, 0.0, 0.0]
        self._dt = -1.0
        self._a = 1.0

    @property
    def faulted(self) -> bool:
        return self.fault_mask != 0

    def update(self, pressures_pa: Sequence[float] | NDArray[np.float64], dt_s: float) -> int:
        """Feed one reading per line (Pa gauge, 3 values) taken `dt_s` after the last;
        returns the latched fault mask. A non-finite reading is skipped (not a fault)."""
        if len(pressures_pa) != 3:
            raise ValueError(f"pressures_pa: need 3 values, got {len(pressures_pa)}")
        if dt_s != self._dt:
            if not (math.isfinite(dt_s) and dt_s > 0):
                raise ValueError(f"dt_s must be a positive number, got {dt_s!r}")
            self._dt = dt_s
            self._a = 1.0 - math.exp(-2.0 * math.pi * self.filter_hz * dt_s)
        a, f, sig = self._a, self.filtered, self.sigma_pa
        for i in self.lines:
            p = float(pressures_pa[i])
            if p == p and abs(p) != math.inf:
                f[i] += a * (p - f[i])
                if abs(f[i]) > sig:
                    self.fault_mask |= 1 << i
        return self.fault_mask

    def reset(self) -> None:
        self.fault_mask = 0
        self.filtered = [0.0, 0.0, 0.0]


class AngleController:
    """PI controller per angle (theta, phi) in rad: correction = kp e + ki integral(e).

    `limit_rad` clamps each correction (and stops the integral winding up past it).
    """

    def __init__(self, kp: tuple[float, float], ki: tuple[float, float], limit_rad: float) -> None:
        self.kp = np.asarray(kp, dtype=float)
        self.ki = np.asarray(ki, dtype=float)
        for name, v in (("kp", self.kp), ("ki", self.ki)):
            if v.shape != (2,) or not np.all(np.isfinite(v)) or np.any(v < 0):
                raise ValueError(f"{name}: need two finite gains >= 0, got {v!r}")
        if not limit_rad > 0:
            raise ValueError(f"limit_rad must be > 0, got {limit_rad!r}")
        self.limit_rad = float(limit_rad)
        self.integral = np.zeros(2)

    def reset(self) -> None:
        self.integral[:] = 0.0

    def update(self, dt: float, angle_ref: ArrayLike, angle_meas: ArrayLike) -> NDArray[np.float64]:
        """Advance by `dt` s with reference and measured (theta, phi); returns the
        correction (theta, phi) in rad to add to the reference."""
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number, got {dt!r}")
        e = np.asarray(angle_ref, dtype=float) - np.asarray(angle_meas, dtype=float)
        if e.shape != (2,):
            raise ValueError(f"angle_ref/angle_meas: need (theta, phi), got shape {e.shape}")
        self.integral += self.ki * e * dt
        lim = self.limit_rad
        self.integral = np.clip(self.integral, -lim, lim)
        correction: NDArray[np.float64] = np.clip(self.kp * e + self.integral, -lim, lim)
        return correction


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class AngleCompensation:
    """C3: the angle-domain PI on the IMU/MR angle error, mapped to motor master
    displacements through T^-1 ~ IK, the inverse Jacobian at the intended pose
    (dq = J^-1 du). `kin` gives `angles_and_jacobian(q1, q2)` at displacements from
    mid-stroke (the FK table). Runs at the angle sensor's rate."""

    def __init__(self, kin: FKTable, kp: float, ki_hz: float, limit_rad: float = 0.2) -> None:
        self.kin = kin
        self.pi = AngleController((kp, kp), (ki_hz, ki_hz), limit_rad)
        self.dq = (0.0, 0.0)

    def reset(self) -> None:
        self.pi.reset()
        self.dq = (0.0, 0.0)

    def update(self, dt_s: float, q_ref: tuple[float, float], angle_ref: tuple[float, float] | None,
               theta_rad: float, phi_rad: float) -> tuple[float, float]:  # fmt: skip
        """One tick: q_ref the intended actuator displacements, angle_ref the reference
        angles (None or NaN: the intended pose's angles), the measured angles."""
        intended, j = self.kin.angles_and_jacobian(q_ref[0], q_ref[1])
        if angle_ref is None or not (angle_ref[0] == angle_ref[0] and angle_ref[1] == angle_ref[1]):
            angle_ref = intended
        if not (math.isfinite(theta_rad) and math.isfinite(phi_rad)):
            return self.dq
        # the azimuth wraps at +-pi: measure it on the reference's branch
        theta_meas = angle_ref[0] - _wrap(angle_ref[0] - theta_rad)
        u_t, u_p = self.pi.update(dt_s, angle_ref, (theta_meas, phi_rad)).tolist()
        a, b, c, d = float(j[0][0]), float(j[0][1]), float(j[1][0]), float(j[1][1])
        det = a * d - b * c
        if abs(det) < 1e-12:
            return self.dq  # singular: keep the last correction
        self.dq = ((d * u_t - b * u_p) / det, (-c * u_t + a * u_p) / det)
        return self.dq
