"""Needle insertion axis: motion transmission (N1), servo bandwidth (N2), small-step loss
(N4) from master/slave z; force transparency by push and pull and by line length (N3) and
force sensitivity (N5) from the master's force and the needle's load.

Validity gates (inconclusive with the reason): the master must move above its noise and
the slave follow it (r >= MIN_R) for N1; at least `MIN_SMALL_STEPS` small steps for N4;
for N3/N5 the master force must sweep within each selection and the needle force follow
it (r >= MIN_FORCE_R); N2 has the frequency-response gates (`checks.frequency`)."""

from __future__ import annotations

import numpy as np

from mrlab.validate.analysis import Plateau, align, line_fit, segment_staircase, settled_mean
from mrlab.validate.analysis.excitation import noise_sigma
from mrlab.validate.checks.base import CheckDef, Context
from mrlab.validate.checks.frequency import frequency_response, gate

MIN_R = 0.9  # a follower's Pearson r below this: it does not follow, the ratio means nothing
MIN_SMALL_STEPS = 3
MIN_SWEEP = 0.25  # the master force must vary by this share of its peak within a selection
MIN_FORCE_R = 0.5  # looser for forces: friction (a dead band) lowers r on a real, failing rig


def check_insertion_motion(ctx: Context) -> None:
    if not ctx.require("master_z", "slave_z", names=["motion_ratio", "small_step_loss"]):
        _bandwidth(ctx)
        return
    t, m, s = align(*ctx.sig("master_z"), *ctx.sig("slave_z"))
    win = (float(t[0]), float(t[-1]))
    tail = ctx.param("settle_tail")
    lo, hi = (float(v) for v in ctx.param("small_step_m"))
    st = segment_staircase(t, m, min_step=lo, speed_tol=ctx.param("speed_tol_m_s"),
                           min_hold_s=ctx.param("min_hold_s"), smooth_s=ctx.param("smooth_s"))
    mlev = np.array([settled_mean(m, p, tail=tail) for p in st.plateaus])
    slev = np.array([settled_mean(s, p, tail=tail) for p in st.plateaus])
    if len(st.plateaus) >= 5 and np.ptp(mlev) > 0:
        f, basis = line_fit(mlev, slev), "settled holds"
    elif np.ptp(m) > 0:
        f, basis = line_fit(m, s), "all samples"
    else:
        f, basis = None, ""
    sig = noise_sigma(m)
    if f is None or np.ptp(m) < ctx.param("min_range_m"):
        ctx.inconclusive("motion_ratio", f"master_z moves only {np.ptp(m) * 1e3:.3g} mm", win)
    elif np.ptp(m) < gate(ctx, "min_input_snr") * sig:
        ctx.inconclusive("motion_ratio", f"master_z does not move above its noise: peak-to-peak {np.ptp(m) * 1e3:.3g} mm "
                         f"vs noise sigma {sig * 1e3:.3g} mm", win)
    elif not f.r >= MIN_R:
        ctx.inconclusive("motion_ratio", f"slave_z does not follow master_z (r = {f.r:.2f} over {basis}, need "
                         f"{MIN_R}): no ratio to read", win, value=f.slope)
    else:
        ctx.judge("motion_ratio", f.slope, win, details={"basis": basis, "pearson_r": f.r, "intercept_m": f.intercept,
                                                          "master_range_m": float(np.ptp(m)), "n": f.n})
    sized = [k for k in st.steps if lo <= abs(k.size) <= hi]
    # a small step of the transmission is one where the slave holds too, on both sides (it
    # moves less than the smallest counted step over each settled tail): a master that
    # drifts while something else drives the slave (the motor master's N2 chirp pushing
    # back on the operator's hand) is not one
    srange = [_settled_ptp(s, p, tail) for p in st.plateaus]
    small = [k for k in sized if max(srange[k.before], srange[k.after]) < lo]
    if len(small) < MIN_SMALL_STEPS:
        ctx.inconclusive("small_step_loss", f"{len(small)} master_z steps of {lo * 1e3:g}-{hi * 1e3:g} mm with the "
                         f"slave holding found ({len(sized) - len(small)} more with the slave moving), "
                         f"need {MIN_SMALL_STEPS}", win)
    else:
        dm = np.array([mlev[k.after] - mlev[k.before] for k in small])
        ds = np.array([slev[k.after] - slev[k.before] for k in small])
        loss = 1.0 - ds / dm
        w = (st.plateaus[small[0].before].t_start_s, st.plateaus[small[-1].after].t_end_s)
        # where the loss is: a reversal costs the seal's dead zone (friction x line compliance,
        # docs/simulator.md "N4 on long lines"), steps in one direction next to nothing
        reversals = int(np.sum(np.sign(dm[1:]) != np.sign(dm[:-1])))
        ctx.judge("small_step_loss", float(np.mean(loss)), w,
                  details={"n_steps": len(small), "n_slave_moving": len(sized) - len(small), "median_loss": float(np.median(loss)), "max_loss": float(loss.max()),
                           "mean_master_step_m": float(np.mean(np.abs(dm))), "n_reversals": reversals,
                           "lost_motion_m": float(np.sum(np.abs(dm) - ds * np.sign(dm)))})
    _bandwidth(ctx)


def _settled_ptp(x: np.ndarray, plateau: Plateau, tail: float) -> float:
    """Peak-to-peak of x over the settled tail of a plateau (the span `settled_mean` uses)."""
    a = plateau.end - max(1, int(round((plateau.end - plateau.start) * tail)))
    return float(np.ptp(np.asarray(x)[a:plateau.end]))


def _bandwidth(ctx: Context) -> None:
    """N2 from the insertion setpoint cmd_z (z12r) to the slave z (z_s); the published
    figure is for one line length, so other lengths are inconclusive."""
    if not ctx.wants("bandwidth"):
        return
    names = ["bandwidth", "coherence", "delay"]
    if not ctx.require("cmd_z", "slave_z", names=names):
        return
    t, r, z = align(*ctx.sig("cmd_z"), *ctx.sig("slave_z"))
    if np.ptp(r) < ctx.param("min_range_m"):
        ctx.inconclusive_all("cmd_z does not move: no insertion excitation", (float(t[0]), float(t[-1])), names=names)
        return
    length = ctx.run.metadata.get("tubing_length_m")
    ref, tol = ctx.param("bandwidth_line_length_m"), ctx.param("line_length_tolerance_m")
    sub = ctx.__class__(ctx.run, ctx.group, ctx.spec, ctx.kind, ctx.baseline)
    frequency_response(sub, t, r, z, band_key="band_hz", what="cmd_z")
    for v in sub.out:
        if v.check_id.endswith(".bandwidth") and v.status != "inconclusive":
            if length is None:
                v.status, v.reason = "inconclusive", f"N2 is stated for a {ref:g} m line; run has no tubing_length_m"
                v.margin = float("nan")
            elif abs(float(length) - ref) > tol:
                v.status = "inconclusive"
                v.reason = f"N2 is stated for a {ref:g} m line; this run's line is {float(length):g} m"
                v.margin = float("nan")
    ctx.out.extend(sub.out)


def _force_gate(fm: np.ndarray, fn: np.ndarray) -> str:
    """Why a force ratio over these samples means nothing ('' when it does): the master
    force must sweep (not hold one value) and the needle force follow it."""
    a = np.abs(fm)
    if not np.ptp(a) >= MIN_SWEEP * float(a.max()):
        return f"master force does not sweep (stays within {np.ptp(a):.3g} N of {float(a.max()):.3g} N): no ramp to compare"
    r = float(np.corrcoef(fm, fn)[0, 1]) if np.std(fn) > 0 else 0.0
    if not r >= MIN_FORCE_R:
        return f"needle force does not follow the master force (r = {r:.2f}, need {MIN_FORCE_R})"
    return ""


def _through_origin(x: np.ndarray, y: np.ndarray) -> float:
    return float(x @ y / (x @ x)) if x.size and x @ x > 0 else float("nan")


def check_insertion_force(ctx: Context) -> None:
    if not ctx.require("master_force", "needle_force"):
        return
    t, fm, fs = align(*ctx.sig("master_force"), *ctx.sig("needle_force"))
    win = (float(t[0]), float(t[-1]))
    fmin = ctx.param("min_force_n")
    length = ctx.run.metadata.get("tubing_length_m")
    short = ctx.param("short_line_max_m")
    for label, sel in (("push", fm >= fmin), ("pull", fm <= -fmin)):
        n = int(np.count_nonzero(sel))
        names = [f"transparency_{label}", f"transparency_{label}_long_line"]
        if n < ctx.param("min_samples"):
            for nm in names:
                ctx.inconclusive(nm, f"only {n} samples with {label} force beyond {fmin} N", win)
            continue
        why = _force_gate(fm[sel], fs[sel])
        if why:
            for nm in names:
                ctx.inconclusive(nm, f"{label}: {why}", win)
            continue
        ratio = _through_origin(fm[sel], fs[sel])
        idx = np.flatnonzero(sel)
        w = (float(t[idx[0]]), float(t[idx[-1]]))
        det = {"n_samples": n, "mean_master_force_n": float(np.mean(fm[sel])), "mean_needle_force_n": float(np.mean(fs[sel])),
               "tubing_length_m": None if length is None else float(length), "short_line_max_m": short}
        if length is None:
            for nm in names:
                ctx.inconclusive(nm, "no tubing_length_m metadata: the N3 threshold depends on line length", w,
                                 value=ratio, details=det)
        else:
            ctx.judge(names[0] if float(length) <= short else names[1], ratio, w, details=det)
    lo, hi = (float(v) for v in ctx.param("sensitivity_band_n"))
    sel = (np.abs(fm) >= lo) & (np.abs(fm) <= hi)
    n = int(np.count_nonzero(sel))
    why = _force_gate(fm[sel], fs[sel]) if n >= ctx.param("min_samples") else ""
    if n < ctx.param("min_samples"):
        ctx.inconclusive("sensitivity", f"only {n} samples with |master force| in {lo}-{hi} N", win)
    elif why:
        ctx.inconclusive("sensitivity", f"|master force| {lo}-{hi} N: {why}", win)
    else:
        ctx.judge("sensitivity", _through_origin(fm[sel], fs[sel]), win,
                  details={"band_n": [lo, hi], "n_samples": n})


MOTION = CheckDef(
    check_insertion_motion,
    frozenset({"motion_ratio", "small_step_loss", "bandwidth", "coherence", "delay"}),
    needs=("master_z", "slave_z"),
    optional=("cmd_z",),
    params=("small_step_m", "speed_tol_m_s", "min_hold_s", "smooth_s", "settle_tail", "min_range_m", "band_hz",
            "segment_s", "min_coherence", "bandwidth_line_length_m", "line_length_tolerance_m"),
)
FORCE = CheckDef(
    check_insertion_force,
    frozenset({"transparency_push", "transparency_pull", "transparency_push_long_line",
               "transparency_pull_long_line", "sensitivity"}),
    needs=("master_force", "needle_force"),
    optional=("tubing_length_m metadata",),
    params=("min_force_n", "short_line_max_m", "min_samples", "sensitivity_band_n"),
)
