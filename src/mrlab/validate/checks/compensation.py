"""Angle feedback compensation (C3, C4): needle angle error before and after the feedback
is switched on; the closed loop must improve on the open loop.

Reference: the angles the rig logged as its reference (`imu_theta_ref`, `imu_phi_ref`,
e.g. columns `imu_theta_ref_deg`), else the angle the human master commands,
FK(master_q1, master_q2), what the needle would do through a perfect 1:1 transmission.
The error is IMU angle minus the reference, sampled on the IMU's clock.
"""

from __future__ import annotations

import numpy as np

from mrlab.validate.analysis import error_stats, rising_edges
from mrlab.validate.checks.base import CheckDef, Context
from mrlab.validate.checks.fk import fk_on, forward_angles, wrap_angle

META_SWITCH = "angle_feedback_on_s"


def switch_time(ctx: Context) -> tuple[float | None, str]:
    """Time the angle feedback was switched on: the first 0 -> 1 of ctrl_angle_feedback,
    else the run metadata `angle_feedback_on_s`."""
    if ctx.has("ctrl_angle_feedback"):
        t, fb = ctx.sig("ctrl_angle_feedback")
        on = rising_edges(fb > 0.5)
        on = on[on > 0]
        if on.size:
            return float(t[on[0]]), "ctrl_angle_feedback"
    raw = ctx.run.metadata.get(META_SWITCH)
    if raw is not None:
        try:
            return float(raw), f"metadata {META_SWITCH}"
        except ValueError:
            return None, f"metadata {META_SWITCH}={raw!r} is not a number"
    return None, "no 0->1 edge on ctrl_angle_feedback and no angle_feedback_on_s metadata"


MIN_FINITE = 0.9  # at least this fraction of a window's error samples finite, else inconclusive
BLOCKS = 10  # the rms's standard error from its spread over this many blocks of a window
DEFAULTS = {"coverage_k": 0.0}  # v1 has no coverage gate; v2: an improvement within k se of 0 is inconclusive


def rms_se(e: np.ndarray) -> float:
    """Standard error of the rms of an error column from the spread of its mean square
    over BLOCKS consecutive blocks (robust to the error being slow, i.e. correlated)."""
    e = e[np.isfinite(e)]
    if e.size < 2 * BLOCKS:
        return float("nan")
    ms = np.array([np.mean(b**2) for b in np.array_split(e, BLOCKS)])
    rms = float(np.sqrt(np.mean(e**2)))
    return float(np.std(ms, ddof=1) / np.sqrt(BLOCKS) / (2 * rms)) if rms > 0 else float("nan")


def reference(ctx: Context, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, str] | str:
    """(theta_ref, phi_ref, what) on the IMU's times `t`, or why there is none."""
    if ctx.has("imu_theta_ref", "imu_phi_ref"):
        _, rt = ctx.sig("imu_theta_ref")
        _, rp = ctx.sig("imu_phi_ref")
        return rt, rp, "logged imu_theta_ref, imu_phi_ref"
    ref_th, ref_ph = fk_on(ctx, t, "master_", forward_angles)
    return ref_th, ref_ph, "FK(master_q1, master_q2)"


def check_angle_compensation(ctx: Context) -> None:
    if not ctx.require("imu_theta", "imu_phi"):
        return
    if not ctx.has("imu_theta_ref", "imu_phi_ref") and not ctx.has("master_q1", "master_q2"):
        ctx.not_applicable_all(["imu_theta_ref and imu_phi_ref, or master_q1 and master_q2 (the reference)"])
        return
    t_on, source = switch_time(ctx)
    span = ctx.span()
    if t_on is None:
        ctx.inconclusive_all(f"feedback switch time unknown: {source}", span)
        return
    t, th = ctx.sig("imu_theta")
    _, ph = ctx.sig("imu_phi")
    ref = reference(ctx, t)
    if isinstance(ref, str):
        ctx.inconclusive_all(ref, span)
        return
    ref_th, ref_ph, what = ref
    e_th, e_ph = wrap_angle(th - ref_th), wrap_angle(ph - ref_ph)
    settle = ctx.param("settle_s")
    ol = (t >= t[0]) & (t < t_on)
    cl = t >= t_on + settle
    min_s = ctx.param("min_window_s")
    w_ol, w_cl = (float(t[0]), t_on), (t_on + settle, float(t[-1]))
    if w_ol[1] - w_ol[0] < min_s or w_cl[1] - w_cl[0] < min_s or ol.sum() < 10 or cl.sum() < 10:
        ctx.inconclusive_all(f"open ({w_ol[1] - w_ol[0]:.3g} s) or closed ({w_cl[1] - w_cl[0]:.3g} s) loop window shorter than {min_s:g} s", span)
        return
    for axis, e in (("theta", e_th), ("phi", e_ph)):
        fin_o, fin_c = float(np.isfinite(e[ol]).mean()), float(np.isfinite(e[cl]).mean())
        if min(fin_o, fin_c) < MIN_FINITE:
            ctx.inconclusive_all(f"{axis}: only {100 * min(fin_o, fin_c):.0f} % of the angle error samples are finite in the "
                                 f"{'open' if fin_o < fin_c else 'closed'} loop window (reference or IMU gaps)", span,
                                 names=[f"{axis}_improvement", f"{axis}_rms_closed", f"{axis}_max_closed"])
            continue
        so, sc = error_stats(e[ol]), error_stats(e[cl])
        det = {"switch_t_s": t_on, "switch_source": source, "reference": what,
               "open_rms_rad": so.rms, "open_max_rad": so.max_abs, "open_mean_rad": so.mean,
               "closed_rms_rad": sc.rms, "closed_max_rad": sc.max_abs, "closed_mean_rad": sc.mean}
        whole = (float(t[0]), float(t[-1]))
        imp = 1.0 - sc.rms / so.rms if so.rms > 0 else float("nan")
        se_o, se_c = rms_se(e[ol]), rms_se(e[cl])
        se_imp = (sc.rms / so.rms) * float(np.hypot(se_o / so.rms, se_c / sc.rms)) if so.rms > 0 and sc.rms > 0 else float("nan")
        k_cov = ctx.param("coverage_k", DEFAULTS["coverage_k"])
        det_i = {**det, "improvement_se": se_imp, "coverage_k": k_cov}
        rule = ctx.rule(f"{axis}_improvement")[0]
        if k_cov > 0 and rule is not None and np.isfinite(imp) and np.isfinite(se_imp) \
                and abs(imp - (rule.lo - rule.tolerance)) < k_cov * se_imp:
            ctx.inconclusive(f"{axis}_improvement", f"improvement {imp:.3g} is within {k_cov:g} x its standard error "
                             f"{se_imp:.2g} of the limit {rule.lo - rule.tolerance:.3g}: the loop's effect is not resolved",
                             whole, value=imp, details=det_i)
        else:
            ctx.judge(f"{axis}_improvement", imp, whole, details=det_i,
                      reason="" if np.isfinite(imp) else "zero open-loop error: nothing to improve on")
        ctx.judge(f"{axis}_rms_closed", sc.rms, w_cl, details=det)
        ctx.judge(f"{axis}_max_closed", sc.max_abs, w_cl, details=det)


CHECK = CheckDef(
    check_angle_compensation,
    frozenset({"theta_improvement", "phi_improvement", "theta_rms_closed", "phi_rms_closed",
               "theta_max_closed", "phi_max_closed"}),
    needs=("imu_theta", "imu_phi", "imu_theta_ref and imu_phi_ref, else master_q1, master_q2 and mrlab.kinematics"),
    optional=("ctrl_angle_feedback or metadata angle_feedback_on_s",),
    params=("min_window_s", "settle_s"),
)
