"""Collaborative assisted penetration (C1): peak needle load before puncture, mean load,
mean line-3 pressure and needle deflection of the 20 Hz assisted trials, each against the
unassisted trials: those of a baseline run of the same rig when one is given, else the
run's own unassisted phase (C1's protocol toggles the motor master between modes of
0-20 Hz, so one run may hold both). Without any unassisted trial the measurements are
reported, the verdicts inconclusive.

A run is segmented into trials, one per puncture: every sharp fall of the needle load
after which the load stays at least `MIN_PUNCTURE_DROP` below the peak it reached from a
fresh contact. Each trial's assist is read from the motor master (motor_z) over its
deflection phase (contact to puncture): amplitude, then frequency (from half-cycles: the
phase lasts ~0.15 s, too short for an FFT's resolution). The means of an assisted trial
are of what lies under the oscillation (a least-squares trend with the oscillation fitted
out): the deflection phase holds only a few periods of 20 Hz, and a plain mean over a
fraction of a period keeps a residue of the superposed oscillation (on the line pressure,
which the motor master pumps directly, ~10 % of the mean).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from mrlab.signals import RunSignals
from mrlab.validate.analysis import moving_average, uniform_rate_hz
from mrlab.validate.checks.base import NAN, CheckDef, Context

MIN_PUNCTURE_DROP = 0.3  # a puncture loses at least 30 % of its peak load (as in detect_kind)
CONTACT_SMOOTH_S = 0.01  # contact is read on the load smoothed this much (or over one assist period)
ASSIST_LOOKBACK_S = 0.25  # the assist frequency is read from this long before contact, too
HARMONICS = 6  # harmonics of the assist fitted out of the means (the line pressure is far from sinusoidal)
MEASURES = ("peak_force_n", "mean_force_n", "mean_pressure_pa", "mean_deflection_m")
# validity gates a spec older than them (v1) does not set: trials needed on each side, and
# the coverage factor k: a reduction within k standard errors of its limit is inconclusive
DEFAULTS = {"min_trials": 1, "coverage_k": 0.0}
SIGNAL_OF = {"mean_pressure_pa": "line3", "mean_deflection_m": "needle_deflection"}


@dataclass(frozen=True)
class Penetration:
    """One insertion through a membrane: load from contact to puncture; the means are
    over that deflection phase (of what lies under an assist oscillation, if any)."""

    t_contact_s: float
    t_puncture_s: float
    peak_force_n: float
    mean_force_n: float
    mean_pressure_pa: float
    mean_deflection_m: float
    drop_n: float  # fall of the smoothed load at the puncture


def _event(raw: np.ndarray, f: np.ndarray, k: int, a_min: int, *, w: int, n_s: int, m: int,
           contact_frac: float) -> tuple[int, int, int] | None:
    """(contact, peak, puncture) sample indices of the fall of the smoothed load `f` at
    k, searching no earlier than `a_min`; None if it is no puncture: the load must stay
    below (1 - MIN_PUNCTURE_DROP) of its peak for 2 drop windows after the fall (an
    oscillation's trough does not: the load climbs back), and must have risen from a
    fresh contact since `a_min`."""
    a, b = max(a_min, k - n_s), min(raw.size, k + w + n_s + 1)
    seg = raw[a:b]
    # the smoothing spreads the fall over n_s samples: the puncture is the sharpest raw
    # fall (over ~5 ms) near it; the peak is the largest load before it
    i_punct = a + int(np.nanargmax(seg[:-m] - seg[m:])) if seg.size > m else k
    if i_punct <= a_min:
        return None
    i_peak = a_min + int(np.nanargmax(raw[a_min : i_punct + 1]))
    peak = float(raw[i_peak])
    after = raw[i_punct + m : i_punct + m + 2 * w]
    if not peak > 0 or after.size == 0 or np.nanmax(after) > (1.0 - MIN_PUNCTURE_DROP) * peak:
        return None
    below = np.flatnonzero(f[a_min:i_peak] < contact_frac * f[i_peak])
    if below.size == 0 and a_min > 0:
        return None  # the load never left the previous trial's level: no fresh contact
    i0 = a_min + int(below[-1]) if below.size else 0
    return i0, i_peak, i_punct


def find_punctures(
    t_s: np.ndarray,
    force_n: np.ndarray,
    *,
    drop_window_s: float,
    contact_frac: float,
    smooth_s: float,
) -> list[tuple[int, int, int, float]]:
    """Every puncture in the run, in time order: (contact, peak, puncture) indices and
    the fall of the smoothed load. Candidates are the local maxima of the fall of the
    load (smoothed over `smooth_s`) within `drop_window_s`; a candidate is a puncture if
    the raw load then stays below (1 - MIN_PUNCTURE_DROP) of the peak it reached (see
    `_event`); contact is the last time before the peak that the load was below
    `contact_frac` of it, after the previous puncture."""
    from scipy.ndimage import maximum_filter1d  # deferred: start-up time (issue 19), loads scipy only when used

    fs = uniform_rate_hz(t_s)
    raw = np.asarray(force_n, dtype=np.float64)
    n_s = max(1, int(round(smooth_s * fs)))
    f = moving_average(raw, n_s)
    w = max(1, int(round(drop_window_s * fs)))
    if f.size <= w + 2 or not np.nanmax(f) > 0:
        return []
    drop = np.r_[f[:-w] - f[w:], np.zeros(w)]
    drop = np.where(np.isfinite(drop), drop, 0.0)
    m = max(1, int(round(0.005 * fs)))
    # candidates: the largest fall within +-(window + smoothing) of itself, and not
    # negligible beside the run's largest
    peak_fall = maximum_filter1d(drop, size=2 * (w + n_s) + 1, mode="nearest")
    cands = np.flatnonzero((drop == peak_fall) & (drop > 0) & (drop >= 0.05 * drop.max()))
    out: list[tuple[int, int, int, float]] = []
    a_min = 0
    for k in cands:
        if k < a_min:
            continue
        ev = _event(raw, f, int(k), a_min, w=w, n_s=n_s, m=m, contact_frac=contact_frac)
        if ev is None:
            continue
        out.append((*ev, float(drop[k])))
        # the next trial starts once the load has really fallen: on a noisy load the
        # sharpest 5 ms fall can sit a few samples before the drop, the peak still after it
        fell = np.flatnonzero(raw[ev[2] + 1:] < (1.0 - MIN_PUNCTURE_DROP) * raw[ev[1]])
        a_min = ev[2] + 1 + (int(fell[0]) if fell.size else 0)
    return out


def _underlying_mean(ts: np.ndarray, v: np.ndarray, t0: float, t1: float, assist_hz: float | None) -> float:
    """Mean of v over [t0, t1]; with an assist oscillation of `assist_hz`, the mean of
    what lies under it: v is fitted by least squares with a quadratic trend plus the
    oscillation (fundamental and HARMONICS - 1 harmonics), and the trend's mean is
    returned. A plain
    mean over a window that is not a whole number of periods keeps a residue of the
    oscillation (up to ~1/(pi n) of its amplitude over n periods)."""
    sel = (ts >= t0) & (ts <= t1)
    x = np.asarray(v, dtype=np.float64)[sel]
    if x.size == 0:
        return NAN
    span = t1 - t0
    if assist_hz is None or not (np.isfinite(assist_hz) and assist_hz > 0) or span * assist_hz < 1.0 or x.size < 20:
        return float(np.mean(x))
    u = (ts[sel] - t0) / span  # 0..1
    ph = 2 * np.pi * assist_hz * (ts[sel] - t0)
    a = np.column_stack([np.ones_like(u), u, u * u] + [f(k * ph) for k in range(1, HARMONICS + 1) for f in (np.sin, np.cos)])
    c, *_ = np.linalg.lstsq(a, x, rcond=None)
    return float(c[0] + c[1] / 2 + c[2] / 3)  # mean of the trend over u in [0, 1]


def _contact(raw: np.ndarray, fs: float, i_floor: int, i_peak: int, frac: float, assist_hz: float | None,
             default: int) -> int:
    """Contact: the last sample in [i_floor, i_peak) at which the load, smoothed over one
    period of the assist (which nulls it) or CONTACT_SMOOTH_S, was below `frac` of the
    peak; `default` if none. (The puncture search's smoothing, smooth_s, spreads a rise
    of a few tenths of a second by tens of ms.)"""
    n = int(round(fs / assist_hz)) if assist_hz is not None and np.isfinite(assist_hz) and assist_hz > 0 \
        else int(round(CONTACT_SMOOTH_S * fs))
    fc = moving_average(raw, max(1, n))
    below = np.flatnonzero(fc[i_floor:i_peak] < frac * raw[i_peak])
    return i_floor + int(below[-1]) if below.size else default


def _penetration(t_s: np.ndarray, force: np.ndarray, i0: int, i_peak: int, i_punct: int, drop: float, *,
                 pressure_pa: tuple[np.ndarray, np.ndarray] | None = None,
                 deflection_m: tuple[np.ndarray, np.ndarray] | None = None,
                 assist_hz: float | None = None) -> Penetration:
    t = np.asarray(t_s, dtype=np.float64)
    raw = np.asarray(force, dtype=np.float64)
    t0, t1 = float(t[i0]), float(t[i_punct])

    def mean(sig: tuple[np.ndarray, np.ndarray] | None) -> float:
        return NAN if sig is None else _underlying_mean(np.asarray(sig[0], dtype=np.float64), sig[1], t0, t1, assist_hz)

    return Penetration(t0, t1, float(raw[i_peak]), mean((t, raw)), mean(pressure_pa), mean(deflection_m), drop)


def measure_penetration(
    t_s: np.ndarray,
    force_n: np.ndarray,
    *,
    drop_window_s: float,
    contact_frac: float,
    smooth_s: float,
    pressure_pa: tuple[np.ndarray, np.ndarray] | None = None,
    deflection_m: tuple[np.ndarray, np.ndarray] | None = None,
    assist_hz: float | None = None,
) -> Penetration | None:
    """The run's largest puncture (see `find_punctures`); means over contact..puncture
    (of the trend under an `assist_hz` oscillation, if given). None when the load never
    rises to a puncture (no penetration in the run)."""
    t = np.asarray(t_s, dtype=np.float64)
    ev = find_punctures(t, force_n, drop_window_s=drop_window_s, contact_frac=contact_frac, smooth_s=smooth_s)
    if not ev:
        return None
    k = max(range(len(ev)), key=lambda j: ev[j][3])
    i0, i_peak, i_punct, drop = ev[k]
    i_floor = ev[k - 1][2] + 1 if k > 0 else 0
    i0 = _contact(np.asarray(force_n, dtype=np.float64), uniform_rate_hz(t), i_floor, i_peak, contact_frac, assist_hz, i0)
    return _penetration(t, force_n, i0, i_peak, i_punct, drop, pressure_pa=pressure_pa, deflection_m=deflection_m,
                        assist_hz=assist_hz)


@dataclass(frozen=True)
class Trial:
    """One puncture and the assist the motor master superposed during its deflection
    phase: `assist_hz` 0 when it held still, NaN when motor_z is not logged."""

    pen: Penetration
    assist_hz: float
    assist_amplitude_m: float

    def as_dict(self) -> dict[str, float]:
        return {**asdict(self.pen), "assist_hz": self.assist_hz, "assist_amplitude_m": self.assist_amplitude_m}


def _oscillation_hz(t: np.ndarray, z: np.ndarray, amp: float) -> float:
    """Frequency of a (detrended) oscillation from its half-cycles: flips of a Schmitt
    trigger at +-amp/4, interpolated between samples. Over the few periods of a
    deflection phase this resolves the frequency to ~1 %, where an FFT of the same window
    resolves only 1/window (~8 Hz for 0.13 s). NaN with fewer than 3 flips."""
    h = 0.25 * amp
    flips, state = [], 0
    for i in range(1, z.size):
        if state <= 0 and z[i] > h:
            state = 1
        elif state >= 0 and z[i] < -h:
            state = -1
        else:
            continue
        # the mid-level crossing just before the flip, interpolated
        j = i
        while j > 0 and np.sign(z[j - 1]) == np.sign(z[i]):
            j -= 1
        if j == 0:
            continue
        a, b = z[j - 1], z[j]
        flips.append(t[j - 1] + (t[j] - t[j - 1]) * (a / (a - b) if a != b else 0.5))
    if len(flips) < 3:
        return NAN
    return float((len(flips) - 1) / (2.0 * (flips[-1] - flips[0])))


def _assist(ctx: Context, run: RunSignals, t0: float, t1: float, t_floor: float) -> tuple[float, float]:
    """(frequency, amplitude) of motor_z's oscillation over the deflection phase [t0, t1]
    (trend removed); the frequency is read from up to ASSIST_LOOKBACK_S before it as
    well (the same trial's mode), never before `t_floor` (the previous puncture)."""
    if not run.has("motor_z"):
        return NAN, NAN
    tz, z = run.signal("motor_z") if run is not ctx.run else ctx.sig("motor_z")
    sel = (tz >= t0) & (tz <= t1)
    if np.count_nonzero(sel) <= 16:
        return NAN, NAN
    zz = z[sel] - np.polyval(np.polyfit(tz[sel], z[sel], 1), tz[sel])
    amp = float(np.sqrt(2) * np.std(zz))
    if amp < ctx.param("min_assist_amplitude_m"):
        return 0.0, amp  # no assist: an unassisted trial
    wide = (tz >= max(t_floor, t0 - ASSIST_LOOKBACK_S)) & (tz <= t1)
    tw = tz[wide]
    zw = z[wide] - np.polyval(np.polyfit(tw, z[wide], 1), tw)
    hz = _oscillation_hz(tw, zw, amp)
    if not np.isfinite(hz):
        spec = np.abs(np.fft.rfft(zz * np.hanning(zz.size)))
        fr = np.fft.rfftfreq(zz.size, d=float(np.median(np.diff(tz[sel]))))
        hz = float(fr[1 + int(np.argmax(spec[1:]))]) if spec.size > 1 else NAN
    return hz, amp


def trials(ctx: Context, run: RunSignals) -> list[Trial]:
    """Every puncture of `run` with the assist of its deflection phase; the means of an
    assisted trial are of the trend under its oscillation."""
    t, f = run.signal("needle_force") if run is not ctx.run else ctx.sig("needle_force")
    pressure = run.signal("line3") if run.has("line3") else None
    deflection = run.signal("needle_deflection") if run.has("needle_deflection") else None
    out = []
    t_floor = -np.inf
    fs = uniform_rate_hz(t)
    raw = np.asarray(f, dtype=np.float64)
    frac = ctx.param("contact_frac")
    i_floor = 0
    for i0, i_peak, i_punct, drop in find_punctures(t, f, drop_window_s=ctx.param("drop_window_s"),
                                                    contact_frac=frac, smooth_s=ctx.param("smooth_s")):
        hz, amp = _assist(ctx, run, float(t[i0]), float(t[i_punct]), t_floor)
        i0 = _contact(raw, fs, i_floor, i_peak, frac, hz, i0)  # sharper than the search's
        t_floor, i_floor = float(t[i_punct]), i_punct + 1
        pen = _penetration(t, f, i0, i_peak, i_punct, drop, pressure_pa=pressure, deflection_m=deflection,
                           assist_hz=hz)
        out.append(Trial(pen, hz, amp))
    return out


def _mean_of(ts: list[Trial], name: str) -> float:
    v = np.array([getattr(tr.pen, name) for tr in ts], dtype=float)
    return float(np.mean(v)) if v.size and np.all(np.isfinite(v)) else NAN


def check_penetration(ctx: Context) -> None:
    if not ctx.require("needle_force"):
        return
    found = trials(ctx, ctx.run)
    if not found:
        ctx.inconclusive_all("needle_force never rises to a puncture: no penetration in the run", ctx.span())
        return
    min_hz = ctx.param("min_assist_hz")
    assisted = [tr for tr in found if not (np.isfinite(tr.assist_hz) and tr.assist_hz < min_hz)]
    own_base = [tr for tr in found if tr.assist_hz == 0.0]
    per_trial = [tr.as_dict() for tr in found]
    if not assisted:
        other = sorted({round(tr.assist_hz, 3) for tr in found if tr.assist_hz > 0})
        what = (f"oscillates at {', '.join(f'{h:.3g}' for h in other)} Hz" if other
                else "does not oscillate (an unassisted run)")
        t0, t1 = found[0].pen.t_contact_s, found[-1].pen.t_puncture_s
        ctx.inconclusive_all(f"motor master {what}; C1 states the reductions for the 20 Hz mode", (t0, t1))
        for v in ctx.out:
            v.details.update({"trials": per_trial, **_flat(found[-1])})
        return
    win = (assisted[0].pen.t_contact_s, assisted[-1].pen.t_puncture_s)
    meas = {"trials": per_trial, "assisted_trials": len(assisted), **_flat(assisted[0])}
    if ctx.baseline is not None:
        if not ctx.baseline.has("needle_force"):
            ctx.inconclusive_all("baseline run has no needle_force", win)
            return
        base = [tr for tr in trials(ctx, ctx.baseline) if not tr.assist_hz > 0]  # unassisted (or motor not logged)
        source = "baseline run"
        if not base:
            ctx.inconclusive_all("baseline run shows no unassisted penetration", win)
            return
    elif own_base:
        base, source = own_base, "unassisted trials of this run"
    else:
        ctx.inconclusive_all("no unassisted baseline: no baseline run given and no unassisted trial in the run "
                             "(C1 compares against one)", win)
        for v in ctx.out:
            v.details.update(meas)
        return
    det = {**meas, "baseline_source": source, "baseline_trials": len(base)}
    det.update({f"baseline_{k}": _mean_of(base, k) for k in MEASURES})
    pairs = {
        "peak_force_reduction": "peak_force_n",
        "mean_force_reduction": "mean_force_n",
        "mean_pressure_reduction": "mean_pressure_pa",
        "deflection_reduction": "mean_deflection_m",
    }
    min_n, k_cov = (ctx.param(k, d) for k, d in DEFAULTS.items())
    if len(assisted) < min_n or len(base) < min_n:
        ctx.inconclusive_all(f"too few trials: {len(assisted)} assisted, {len(base)} unassisted ({source}); "
                             f"the spec asks for at least {min_n} of each", win)
        for v in ctx.out:
            v.details.update(det)
        return
    for name, key in pairs.items():
        sig = SIGNAL_OF.get(key)
        if sig is not None and not (ctx.has(sig) and (ctx.baseline is None or ctx.baseline.has(sig))):
            ctx.not_applicable(name, [sig], why="in the run or its baseline")
            continue
        a, b = _mean_of(assisted, key), _mean_of(base, key)
        if not (np.isfinite(a) and np.isfinite(b)) or b == 0:
            ctx.inconclusive(name, "quantity non-finite or zero in the run or the baseline", win, details=det)
            continue
        red = 1.0 - a / b
        se = _reduction_se(assisted, base, key)
        d = {**det, "reduction_se": se, "coverage_k": k_cov}
        rule, _, _ = ctx.rule(name)
        if k_cov > 0 and rule is not None and np.isfinite(se):
            lim = rule.lo - rule.tolerance
            if abs(red - lim) < k_cov * se:
                ctx.inconclusive(name, f"reduction {red:.3g} +- {k_cov:g} x {se:.2g} (trial spread) straddles the limit "
                                       f"{lim:.3g}: more trials are needed to decide", win, value=red, details=d)
                continue
        ctx.judge(name, red, win, details=d)


def _reduction_se(assisted: list[Trial], base: list[Trial], key: str) -> float:
    """Standard error of 1 - mean(a) / mean(b) from the trials' spread (delta method);
    NaN with fewer than two trials on a side (no spread to estimate)."""
    a = np.array([getattr(tr.pen, key) for tr in assisted], dtype=float)
    b = np.array([getattr(tr.pen, key) for tr in base], dtype=float)
    if a.size < 2 or b.size < 2 or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return NAN
    ma, mb = float(a.mean()), float(b.mean())
    if ma == 0 or mb == 0:
        return NAN
    ra = float(a.std(ddof=1)) / abs(ma) / np.sqrt(a.size)
    rb = float(b.std(ddof=1)) / abs(mb) / np.sqrt(b.size)
    return abs(ma / mb) * float(np.hypot(ra, rb))


def _flat(tr: Trial) -> dict[str, float]:
    """The measurements of one trial under the detail names reports have used."""
    p = tr.pen
    return {"peak_force_n": p.peak_force_n, "mean_force_n": p.mean_force_n, "mean_pressure_pa": p.mean_pressure_pa,
            "mean_deflection_m": p.mean_deflection_m, "puncture_drop_n": p.drop_n, "t_puncture_s": p.t_puncture_s,
            "motor_oscillation_hz": tr.assist_hz, "motor_oscillation_amplitude_m": tr.assist_amplitude_m}


CHECK = CheckDef(
    check_penetration,
    frozenset({"peak_force_reduction", "mean_force_reduction", "mean_pressure_reduction", "deflection_reduction"}),
    needs=("needle_force",),
    optional=("line3", "needle_deflection", "motor_z", "baseline run"),
    params=("contact_frac", "drop_window_s", "min_assist_amplitude_m", "min_assist_hz", "smooth_s"),
)
