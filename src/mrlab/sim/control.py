"""Controllers shared by the simulator's batch runs and the live-session engine: pure
classes, no clock, no I/O.

- `PressureFaultMonitor`: the C2 fault, |P| > sigma on any watched line, latched.
- `AngleController`: the C3 SISO controller in the angle domain (PI per angle, with an
  anti-windup clamp); its correction goes through `angle_to_actuator`, the linear map
  T^-1 ~ IK (inverse Jacobian of the forward kinematics at an operating point).
"""

from __future__ import annotations

import numpy as np

from mrlab.kinematics import forward


class PressureFaultMonitor:
    """Raises (and latches) a fault when any watched line's |pressure| exceeds `sigma_pa`.

    The fault mask follows /controller/state: bit i = line i+1 over-pressure.
    """

    def __init__(self, sigma_pa: float, lines: tuple[int, ...] = (0, 1, 2)) -> None:
        if not (np.isfinite(sigma_pa) and sigma_pa > 0):
            raise ValueError(f"sigma_pa must be a positive number, got {sigma_pa!r}")
        if not lines or any(i not in (0, 1, 2) for i in lines):
            raise ValueError(f"lines must be a non-empty subset of (0, 1, 2), got {lines!r}")
        self.sigma_pa = float(sigma_pa)
        self.lines = tuple(lines)
        self.fault_mask = 0

    @property
    def faulted(self) -> bool:
        return self.fault_mask != 0

    def update(self, pressures_pa) -> int:
        """Feed one reading per line (Pa gauge, 3 values); returns the latched fault mask."""
        p = np.asarray(pressures_pa, dtype=float)
        if p.shape != (3,):
            raise ValueError(f"pressures_pa: need 3 values, got shape {p.shape}")
        for i in self.lines:
            if abs(p[i]) > self.sigma_pa:
                self.fault_mask |= 1 << i
        return self.fault_mask

    def first_crossing(self, pressures_pa: np.ndarray) -> int | None:
        """Index of the first row of an (n, 3) block at which the fault would be raised."""
        p = np.asarray(pressures_pa, dtype=float)
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"pressures_pa: need shape (n, 3), got {p.shape}")
        over = np.abs(p[:, list(self.lines)]) > self.sigma_pa
        hit = np.flatnonzero(over.any(axis=1))
        return int(hit[0]) if hit.size else None

    def reset(self) -> None:
        self.fault_mask = 0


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

    def update(self, dt: float, angle_ref, angle_meas) -> np.ndarray:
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
        return np.clip(self.kp * e + self.integral, -lim, lim)


def angle_jacobian(q1_m: float, q2_m: float, *, step_m: float = 1e-5) -> np.ndarray:
    """d(theta, phi)/d(q1, q2) at absolute strokes (q1, q2), central differences, (2, 2)."""
    q = np.array([[q1_m + step_m, q2_m], [q1_m - step_m, q2_m], [q1_m, q2_m + step_m], [q1_m, q2_m - step_m]])
    fk = forward(q[:, 0], q[:, 1])
    th, ph = fk.theta_rad, fk.phi_rad
    return np.array([[th[0] - th[1], th[2] - th[3]], [ph[0] - ph[1], ph[2] - ph[3]]]) / (2 * step_m)


def angle_to_actuator(correction_rad, jacobian: np.ndarray) -> np.ndarray:
    """T^-1: actuator displacements (dq1, dq2) in m that produce an angle change (theta, phi)."""
    return np.linalg.solve(jacobian, np.asarray(correction_rad, dtype=float))
