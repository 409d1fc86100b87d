"""Kinematic consistency and limits: the IMU's needle angles against FK of the slave
displacements (residual rms, and the IMU's clock lag); strokes within the rails (G2),
needle angles w.r.t. gravity within the range (G9), line pressures within the tubing rating (G4)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mrlab.schemas import registry
from mrlab.validate.analysis import error_stats, uniform_rate_hz, xcorr_lag
from mrlab.validate.checks.base import CheckDef, Context
from mrlab.validate.checks.fk import fk_on, forward_angles, gravity_angles, wrap_angle

STROKE_SIGNALS = ("slave_q1", "slave_q2", "master_q1", "master_q2", "motor_q1", "motor_q2")
LINE_SIGNALS = ("line1", "line2", "line3")


def check_kinematic_consistency(ctx: Context) -> None:
    """IMU angles against FK of the slave: reads both topics whole (a streamed validation
    keeps them), since the IMU's lag is a cross-correlation over the whole run."""
    if not ctx.require("imu_theta", "imu_phi", "slave_q1", "slave_q2"):
        return
    t, th = ctx.sig("imu_theta")
    _, ph = ctx.sig("imu_phi")
    win = (float(t[0]), float(t[-1]))
    fth, fph = fk_on(ctx, t, "slave_", forward_angles)
    det: dict[str, Any] = {}
    for axis, meas, model in (("theta", th, fth), ("phi", ph, fph)):
        e = error_stats(wrap_angle(meas - model))
        det[f"{axis}_mean_rad"] = e.mean
        det[f"{axis}_max_rad"] = e.max_abs
        ctx.judge(f"{axis}_residual", e.rms, win, details={"mean_rad": e.mean, "max_abs_rad": e.max_abs})
    # lag of the IMU behind the FK angle: a clock offset between IMU and actuator streams
    fs = uniform_rate_hz(t)
    moving = max(np.ptp(fth), np.ptp(fph))
    if moving < ctx.param("min_motion_rad"):
        ctx.not_applicable("imu_lag", [], why=f"not exercised: the needle angle moves only {moving:.3g} rad "
                           f"(< {ctx.param('min_motion_rad'):g}), so the IMU clock lag is unobservable")
        return
    x, y = (fth, th) if np.ptp(fth) >= np.ptp(fph) else (fph, ph)
    lag = xcorr_lag(x, y, fs, max_lag_s=ctx.param("max_lag_s"))
    ctx.judge("imu_lag", abs(lag.lag_s), win, details={"signed_lag_s": lag.lag_s, "peak_corr": lag.peak_corr, **det})


def _absmax(ctx: Context, signal: str) -> tuple[float, float]:
    """(largest |value|, its first time) of a signal, from the run's figures; as
    `np.nanmax(np.abs(x))` and `np.nanargmax` decide them (NaN when all NaN)."""
    hit = registry().signals[signal]
    col = ctx.digest().topics[hit[0].topic].columns[hit[1].name]
    if col.n == 0:
        raise ValueError("zero-size array to reduction operation fmax which has no identity")
    return col.absmax, col.absmax_t_s


def _largest(ctx: Context, signals: list[str]) -> tuple[str, float, float]:
    """(signal, |value|, time) of the largest |value| among `signals` (ties: the first)."""
    got = {s: _absmax(ctx, s) for s in signals}
    worst = max(((s, got[s][0]) for s in signals), key=lambda x: x[1])
    if math.isnan(worst[1]):
        raise ValueError("All-NaN slice encountered")
    return worst[0], worst[1], got[worst[0]][1]


def check_limits(ctx: Context) -> None:
    """Strokes and line pressures from the run's figures (`Context.digest()`: no whole
    series); the needle angles from the IMU's series (kept whole: the gravity angles are
    a nonlinear function of both IMU columns, not of their extremes)."""
    present = [s for s in STROKE_SIGNALS if ctx.has(s)]
    half = ctx.spec.constant("rail_length_m") / 2
    if not present:
        ctx.not_applicable("stroke", ["|".join(STROKE_SIGNALS)])
    else:
        sig, value, at = _largest(ctx, present)
        ctx.judge("stroke", value, (at, at), details={"signal": sig, "half_rail_m": half, "checked": present})
    names = ["sagittal_range", "axial_range"]
    if ctx.require("imu_theta", "imu_phi", names=names):
        t, th = ctx.sig("imu_theta")
        _, ph = ctx.sig("imu_phi")
        sag, ax = gravity_angles(th, ph)
        for name, a in (("sagittal_range", sag), ("axial_range", ax)):
            rule = ctx.group.rules.get(name)
            if rule is None:
                continue
            i_lo, i_hi = int(np.nanargmin(a)), int(np.nanargmax(a))
            i = i_lo if (a[i_lo] - rule.lo) <= (rule.hi - a[i_hi]) else i_hi  # the extreme nearer its bound
            ctx.judge(name, float(a[i]), (float(t[i]), float(t[i])),
                      details={"min_rad": float(a[i_lo]), "max_rad": float(a[i_hi]),
                               "frame": "world at arch angle 0, w.r.t. gravity"})
    lines = [ln for ln in LINE_SIGNALS if ctx.has(ln)]
    if not lines:
        ctx.not_applicable("line_pressure", ["line1|line2|line3"])
        return
    line, value, at = _largest(ctx, lines)
    ctx.judge("line_pressure", value, (at, at), details={"line": line})


KINEMATIC = CheckDef(
    check_kinematic_consistency,
    frozenset({"theta_residual", "phi_residual", "imu_lag"}),
    needs=("imu_theta", "imu_phi", "slave_q1", "slave_q2", "mrlab.kinematics"),
    params=("max_lag_s", "min_motion_rad"),
)
LIMITS = CheckDef(
    check_limits,
    frozenset({"stroke", "sagittal_range", "axial_range", "line_pressure"}),
    needs=(),
    optional=STROKE_SIGNALS + ("imu_theta", "imu_phi", "mrlab.kinematics") + LINE_SIGNALS,
    constants=("rail_length_m",),
    summarised=STROKE_SIGNALS + LINE_SIGNALS,
)
