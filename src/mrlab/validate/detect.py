"""Recognise a run's experiment kind from its signals when the metadata does not say:
a staircase looks like a staircase, a chirp like a chirp. Returns the kind and why."""

from __future__ import annotations

import numpy as np

from mrlab.signals import RunSignals
from mrlab.validate.analysis import moving_average, rising_edges, segment_staircase, uniform_rate_hz


def _range(run: RunSignals, sig: str) -> float:
    if not run.has(sig):
        return 0.0
    v = run.signal(sig)[1]
    v = v[np.isfinite(v)]
    return float(np.ptp(v)) if v.size else 0.0


def _decimated(t: np.ndarray, x: np.ndarray, rate_hz: float = 100.0) -> tuple[np.ndarray, np.ndarray]:
    fs = uniform_rate_hz(t)
    k = max(1, int(fs // rate_hz))
    return t[::k], x[::k]


def looks_like_staircase(t: np.ndarray, x: np.ndarray) -> tuple[bool, str]:
    """Many equal steps between holds, with at least one reversal."""
    t, x = _decimated(t, x)
    rng = float(np.ptp(x))
    st = segment_staircase(t, x, min_step=max(rng / 400, 1e-5), speed_tol=max(rng / 20, 1e-4),
                           min_hold_s=0.3, smooth_s=0.05)
    sizes = np.abs([s.size for s in st.steps])
    if sizes.size < 10:
        return False, f"{sizes.size} steps"
    med = float(np.median(sizes))
    iqr = float(np.subtract(*np.percentile(sizes, [75, 25])))
    equal = iqr <= 0.25 * med
    ok = equal and len(st.reversals) >= 1 and med < rng / 5
    return ok, f"{sizes.size} steps of ~{med * 1e3:.3g} mm, {len(st.reversals)} reversals"


def looks_like_trapezoid(t: np.ndarray, x: np.ndarray) -> tuple[bool, str]:
    """Holds alternating between two levels (the trapezoid's flats)."""
    t, x = _decimated(t, x)
    rng = float(np.ptp(x))
    st = segment_staircase(t, x, min_step=rng / 4, speed_tol=max(rng / 20, 1e-4), min_hold_s=0.2, smooth_s=0.05)
    lv = st.levels
    if lv.size < 4:
        return False, f"{lv.size} flats"
    lo, hi = np.min(lv), np.max(lv)
    two = np.all((np.abs(lv - lo) < 0.1 * rng) | (np.abs(lv - hi) < 0.1 * rng))
    alternating = np.all(np.diff(np.abs(lv - lo) < 0.1 * rng))
    dur = np.array([p.duration_s for p in st.plateaus])
    steady = float(np.std(dur) / np.mean(dur)) < 0.3  # flats of one length (a slow sine's crests vary)
    ok = bool(two and alternating and steady)
    return ok, f"{lv.size} flats alternating between two levels" + ("" if steady else ", of varying length")


def looks_like_chirp(t: np.ndarray, x: np.ndarray) -> tuple[bool, str]:
    """Zero crossings whose rate spans at least 3x and changes smoothly from one
    half-cycle to the next (one sweep or repeated sweeps; noise and multi-sines jump)."""
    t, x = _decimated(t, x)
    xs = x - moving_average(x, max(3, int(10 * uniform_rate_hz(t))))  # remove drifts slower than ~0.1 Hz
    zc = np.flatnonzero(np.diff(np.signbit(xs)))
    if zc.size < 10:
        return False, f"{zc.size} zero crossings"
    tc = t[zc]
    lf = np.log(0.5 / np.diff(tc))
    lo, hi = np.percentile(lf, [5, 95])
    ratio = float(np.exp(hi - lo))
    step = np.abs(np.diff(lf))
    smooth = float(np.mean(step < 0.15))  # successive half-cycles within 15 % in rate
    ok = ratio > 3 and smooth > 0.8
    return ok, f"zero-crossing rate {np.exp(lo):.2g}-{np.exp(hi):.2g} Hz, {smooth:.0%} smooth half-cycle changes"


def detect_kind(run: RunSignals) -> tuple[str, str]:
    """(kind, reason) from the signals alone; 'free' when nothing matches."""
    if run.has("ctrl_angle_feedback"):
        t, fb = run.signal("ctrl_angle_feedback")
        on = rising_edges(fb > 0.5)
        if np.any(on > 0):
            return "angle_compensation", f"ctrl_angle_feedback switches on at t = {t[on[on > 0][0]]:.3g} s"
    if run.has("ctrl_pressure_loop") and np.any(run.signal("ctrl_pressure_loop")[1] != 0):
        return "virtual_fixture", "servos switch to the pressure loop (ctrl_pressure_loop set)"
    if run.has("ctrl_fault") and np.any(run.signal("ctrl_fault")[1].astype(np.int64) & 0b111):
        return "virtual_fixture", "over-pressure fault bits set on ctrl_fault"
    # the needle's own travel (the master may move more, compressing the line against a load)
    z_rng = _range(run, "slave_z") if run.has("slave_z") else _range(run, "master_z")
    q_rng = max(_range(run, "master_q1"), _range(run, "master_q2"))
    if run.has("needle_force"):
        t, f = run.signal("needle_force")
        fs = moving_average(f, max(1, int(0.02 * uniform_rate_hz(t))))
        peak = float(np.nanmax(fs)) if fs.size else 0.0
        w = max(1, int(0.05 * uniform_rate_hz(t)))
        drop = float(np.nanmax(fs[:-w] - fs[w:])) if fs.size > w else 0.0
        if peak > 0.2 and drop > 0.3 * peak and z_rng > 1e-3:
            return "penetration", f"needle load peaks at {peak:.3g} N then falls by {drop:.3g} N (a puncture)"
    if z_rng > 5e-3 and z_rng > q_rng:
        return "insertion_steps", f"insertion axis moves {z_rng * 1e3:.3g} mm, more than the angulation axes"
    if run.has("master_force") and run.has("needle_force"):
        fm, fn = run.signal("master_force")[1], run.signal("needle_force")[1]
        if np.mean(np.abs(fm) >= 0.5) > 0.05 and np.mean(np.abs(fn) >= 0.25) > 0.05:
            return "insertion_force", "insertion master force beyond 0.5 N felt at the needle, z nearly still"
    if q_rng > 5e-3:
        ax = max(("q1", "q2"), key=lambda a: _range(run, f"master_{a}"))
        t, x = run.signal(f"master_{ax}")
        for kind, test in (("staircase", looks_like_staircase), ("chirp", looks_like_chirp), ("trapezoid", looks_like_trapezoid)):
            ok, why = test(t, x)
            if ok:
                return kind, f"master_{ax}: {why}"
        return "free", f"master_{ax} moves {q_rng * 1e3:.3g} mm in no recognised pattern"
    return "free", "no protocol pattern recognised in the signals"
