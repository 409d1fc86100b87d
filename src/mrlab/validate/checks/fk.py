"""Forward kinematics for the angle checks, from `mrlab.kinematics` (a core package the
validator may import: both are numpy only), bound on first use: loading a spec imports
every check module, and a run whose kind has no angle check never needs it (issue 19)."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from mrlab.validate.checks.base import Context

if TYPE_CHECKING:
    from mrlab.kinematics import absolute_stroke, axis_from_angles, forward, sagittal_axial

FkFn = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
_KINEMATICS = ("absolute_stroke", "axis_from_angles", "forward", "sagittal_axial")


def _bind() -> None:
    """The kinematics names as this module's globals, once (names bound already stay)."""
    if all(n in globals() for n in _KINEMATICS):
        return
    import mrlab.kinematics as k  # deferred: start-up time (issue 19), the angle checks only

    for n in _KINEMATICS:
        globals().setdefault(n, getattr(k, n))


def __getattr__(name: str) -> Any:
    if name in _KINEMATICS:
        _bind()
        return globals()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def forward_angles(q1: np.ndarray, q2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(q1_m, q2_m) arrays -> (theta_rad, phi_rad) arrays.

    Logged displacements are from mid-stroke (schemas/mrlab/actuators.proto);
    `mrlab.kinematics.forward` takes absolute strokes: `absolute_stroke` converts (the
    one helper the simulator's IMU model and the protocols use as well)."""
    _bind()
    r = forward(absolute_stroke(np.asarray(q1, dtype=np.float64)), absolute_stroke(np.asarray(q2, dtype=np.float64)))
    return np.asarray(r.theta_rad, dtype=np.float64), np.asarray(r.phi_rad, dtype=np.float64)


def gravity_angles(theta: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(theta_rad, phi_rad) in the mount frame -> (sagittal_rad, axial_rad) w.r.t. gravity
    (G9), taking the arch at rest (phi_a = 0: mount and world axes agree). The tip points
    along minus the needle axis (pivot -> handle)."""
    _bind()
    sag, ax = sagittal_axial(-axis_from_angles(np.asarray(theta, dtype=np.float64), np.asarray(phi, dtype=np.float64)))
    return np.asarray(sag, dtype=np.float64), np.asarray(ax, dtype=np.float64)


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles (rad) wrapped to [-pi, pi): differences of azimuths stay small."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def fk_on(ctx: Context, t_target: np.ndarray, prefix: str, fk: FkFn) -> tuple[np.ndarray, np.ndarray]:
    """FK of `<prefix>q1`, `<prefix>q2` (signals of the check context `ctx`) interpolated
    at `t_target` (e.g. the IMU's times)."""
    t1, q1 = ctx.sig(prefix + "q1")
    t2, q2 = ctx.sig(prefix + "q2")
    return fk(np.interp(t_target, t1, q1), np.interp(t_target, t2, q2))
