"""Collaborative assisted penetration (C1): peak needle load before puncture, mean load,
mean line-3 pressure and needle deflection, each against an unassisted baseline run of
the same rig. Without a baseline the measurements are reported, the verdicts inconclusive."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mrlab.signals import RunSignals
from mrlab.validate.analysis import moving_average, uniform_rate_hz
from mrlab.validate.checks.base import NAN, CheckDef, Context


@dataclass(frozen=True)
class Penetration:
    """One insertion through a membrane: load from contact to puncture."""

    t_contact_s: float
    t_puncture_s: float
    peak_force_n: float
    mean_force_n: float
    mean_pressure_pa: float
    mean_deflection_m: float
    drop_n: float  # load lost at the puncture


def measure_penetration(
    t_s: np.ndarray,
    force_n: np.ndarray,
    *,
    drop_window_s: float,
    contact_frac: float,
    smooth_s: float,
    pressure_pa: tuple[np.ndarray, np.ndarray] | None = None,
    deflection_m: tuple[np.ndarray, np.ndarray] | None = None,
) -> Penetration | None:
    """Puncture = the largest fall of the (smoothed) load within `drop_window_s`; contact =
    the last time before it that the load was below `contact_frac` of the peak. Means are
    over contact..puncture. None when the load never rises (no penetration in the run)."""
    fs = uniform_rate_hz(t_s)
    raw = np.asarray(force_n, dtype=np.float64)
    n_s = max(1, int(round(smooth_s * fs)))
    f = moving_average(raw, n_s)
    w = max(1, int(round(drop_window_s * fs)))
    if f.size <= w + 2 or not np.nanmax(f) > 0:
        return None
    drop = f[:-w] - f[w:]
    k = int(np.nanargmax(drop))
    # the smoothing spreads the fall over n_s samples: the puncture is the sharpest raw
    # fall (over ~5 ms) near it; the peak is the largest load before it
    a, b = max(0, k - n_s), min(raw.size, k + w + n_s + 1)
    m = max(1, int(round(0.005 * fs)))
    seg = raw[a:b]
    i_punct = a + int(np.nanargmax(seg[:-m] - seg[m:])) if seg.size > m else k
    i_peak = int(np.nanargmax(raw[: i_punct + 1]))
    peak = float(raw[i_peak])
    below = np.flatnonzero(f[:i_peak] < contact_frac * f[i_peak])
    i0 = int(below[-1]) if below.size else 0
    t0, t1 = float(t_s[i0]), float(t_s[i_punct])
    i_peak = i_punct

    def mean_in(sig: tuple[np.ndarray, np.ndarray] | None) -> float:
        if sig is None:
            return NAN
        ts, v = sig
        sel = (ts >= t0) & (ts <= t1)
        return float(np.mean(v[sel])) if np.any(sel) else NAN

    return Penetration(t0, t1, peak, float(np.mean(raw[i0 : i_peak + 1])),
                       mean_in(pressure_pa), mean_in(deflection_m), float(drop[k]))


def _measure(ctx: Context, run: RunSignals) -> Penetration | None:
    t, f = run.signal("needle_force")
    return measure_penetration(
        t, f,
        drop_window_s=ctx.param("drop_window_s"),
        contact_frac=ctx.param("contact_frac"),
        smooth_s=ctx.param("smooth_s"),
        pressure_pa=run.signal("line3") if run.has("line3") else None,
        deflection_m=run.signal("needle_deflection") if run.has("needle_deflection") else None,
    )


def check_penetration(ctx: Context) -> None:
    if not ctx.require("needle_force"):
        return
    pen = _measure(ctx, ctx.run)
    if pen is None:
        ctx.inconclusive_all("needle_force never rises: no penetration in the run", ctx.span())
        return
    win = (pen.t_contact_s, pen.t_puncture_s)
    meas = {"peak_force_n": pen.peak_force_n, "mean_force_n": pen.mean_force_n,
            "mean_pressure_pa": pen.mean_pressure_pa, "mean_deflection_m": pen.mean_deflection_m,
            "puncture_drop_n": pen.drop_n, "t_puncture_s": pen.t_puncture_s}
    if ctx.has("motor_z"):
        tz, z = ctx.sig("motor_z")
        sel = (tz >= pen.t_contact_s) & (tz <= pen.t_puncture_s)
        if np.count_nonzero(sel) > 16:
            zz = z[sel] - np.polyval(np.polyfit(tz[sel], z[sel], 1), tz[sel])
            amp = float(np.sqrt(2) * np.std(zz))
            meas["motor_oscillation_amplitude_m"] = amp
            if amp < ctx.param("min_assist_amplitude_m"):
                meas["motor_oscillation_hz"] = 0.0  # no assist: an unassisted run
            else:
                spec = np.abs(np.fft.rfft(zz * np.hanning(zz.size)))
                fr = np.fft.rfftfreq(zz.size, d=float(np.median(np.diff(tz[sel]))))
                meas["motor_oscillation_hz"] = float(fr[1 + int(np.argmax(spec[1:]))]) if spec.size > 1 else NAN
    f_osc = meas.get("motor_oscillation_hz", NAN)
    if np.isfinite(f_osc) and f_osc < ctx.param("min_assist_hz"):
        what = "does not oscillate (an unassisted run)" if f_osc == 0 else f"oscillates at {f_osc:.3g} Hz"
        ctx.inconclusive_all(f"motor master {what}; C1 states the reductions for the 20 Hz mode", win)
        for v in ctx.out:
            v.details.update(meas)
        return
    if ctx.baseline is None:
        ctx.inconclusive_all("no unassisted baseline run given (C1 compares against one)", win)
        for v in ctx.out:
            v.details.update(meas)
        return
    if not ctx.baseline.has("needle_force"):
        ctx.inconclusive_all("baseline run has no needle_force", win)
        return
    base = _measure(ctx, ctx.baseline)
    if base is None:
        ctx.inconclusive_all("baseline run shows no penetration", win)
        return
    pairs = {
        "peak_force_reduction": (pen.peak_force_n, base.peak_force_n),
        "mean_force_reduction": (pen.mean_force_n, base.mean_force_n),
        "mean_pressure_reduction": (pen.mean_pressure_pa, base.mean_pressure_pa),
        "deflection_reduction": (pen.mean_deflection_m, base.mean_deflection_m),
    }
    det = {**meas, "baseline_peak_force_n": base.peak_force_n, "baseline_mean_force_n": base.mean_force_n,
           "baseline_mean_pressure_pa": base.mean_pressure_pa, "baseline_mean_deflection_m": base.mean_deflection_m}
    for name, (a, b) in pairs.items():
        if not (np.isfinite(a) and np.isfinite(b)) or b == 0:
            ctx.inconclusive(name, "quantity missing or zero in the run or the baseline", win, details=det)
        else:
            ctx.judge(name, 1.0 - a / b, win, details=det)


CHECK = CheckDef(
    check_penetration,
    frozenset({"peak_force_reduction", "mean_force_reduction", "mean_pressure_reduction", "deflection_reduction"}),
    needs=("needle_force",),
    optional=("line3", "needle_deflection", "motor_z", "baseline run"),
    params=("contact_frac", "drop_window_s", "min_assist_amplitude_m", "min_assist_hz", "smooth_s"),
)
