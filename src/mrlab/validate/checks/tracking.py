"""Dynamic tracking (A5): slave vs master on a trapezoid; rms and peak error, and the
lag of the slave behind the master by cross-correlation. Gates: the master must move
above its noise and ramp (a trapezoid holds at its ends, but not for most of the run)."""

from __future__ import annotations

import numpy as np

from mrlab.validate.analysis import align, error_stats, uniform_rate_hz, xcorr_lag
from mrlab.validate.analysis.excitation import excitation
from mrlab.validate.analysis.fopdt import block_mean
from mrlab.validate.checks.base import CheckDef, Context, pick_axis
from mrlab.validate.checks.frequency import gate
from mrlab.validate.checks.motion import LINE_OF_AXIS

MAX_STILL = 0.8  # a trapezoid holds about half its period; a staircase or steps hold ~all of it


def check_dynamic_tracking(ctx: Context) -> None:
    axis = pick_axis(ctx)
    if axis is None:
        ctx.not_applicable_all(["master_q1|master_q2"])
        return
    if not ctx.require(f"master_{axis}", f"slave_{axis}"):
        return
    t, m, s = align(*ctx.sig(f"master_{axis}"), *ctx.sig(f"slave_{axis}"))
    win = (float(t[0]), float(t[-1]))
    rng = float(np.ptp(m))
    if rng < ctx.param("min_range_m"):
        ctx.inconclusive_all(f"master_{axis} moves only {rng * 1e3:.3g} mm: nothing to track", win)
        return
    fs = uniform_rate_hz(t)
    q0 = max(1, int(fs // 250))  # block means to ~250 Hz: the master's motion is far slower
    exc = excitation(block_mean(m, q0), fs / q0)
    if exc.range < gate(ctx, "min_input_snr") * exc.noise_sigma:
        ctx.inconclusive_all(f"master_{axis} does not move above its noise: peak-to-peak {rng * 1e3:.3g} mm vs noise "
                             f"sigma {exc.noise_sigma * 1e3:.3g} mm: not a trapezoid", win)
        return
    if exc.still_fraction > MAX_STILL:
        ctx.inconclusive_all(f"master_{axis} holds still for {exc.still_fraction:.0%} of the run: steps, not a "
                             "trapezoid's ramps", win)
        return
    lag = xcorr_lag(m, s, fs, max_lag_s=ctx.param("max_lag_s"))
    e = error_stats(s - m)
    k = int(round(lag.lag_s * fs)) if np.isfinite(lag.lag_s) else 0
    e_comp = error_stats(s[k:] - m[: m.size - k]) if 0 <= k < m.size // 2 else e
    det = {"axis": axis, "master_range_m": rng, "mean_error_m": e.mean, "lag_peak_corr": lag.peak_corr,
           "rms_error_lag_compensated_m": e_comp.rms, "peak_error_lag_compensated_m": e_comp.max_abs}
    line = LINE_OF_AXIS[axis]
    if ctx.has(line):
        _, p = ctx.sig(line)
        det.update({"line": line, "peak_pressure_pa": float(np.nanmax(np.abs(p)))})
    ctx.judge("rms_error", e.rms, win, details=det)
    ctx.judge("peak_error", e.max_abs, win, details=det)
    if lag.peak_corr < ctx.param("min_lag_corr"):
        ctx.inconclusive("lag", f"cross-correlation peak {lag.peak_corr:.2f} too weak to read a lag", win,
                         value=lag.lag_s, details=det)
    else:
        ctx.judge("lag", lag.lag_s, win, details=det)


CHECK = CheckDef(
    check_dynamic_tracking,
    frozenset({"rms_error", "peak_error", "lag"}),
    needs=("master_q1|master_q2", "slave_q1|slave_q2"),
    optional=("line1|line2",),
    params=("max_lag_s", "min_lag_corr", "min_range_m"),
)
