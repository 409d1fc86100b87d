"""Fault-driven virtual fixture (C2): a line pressure beyond sigma raises the fault; the
motorized servos switch from position to pressure loop, regulating 0 gauge; the motor
master then moves as the mirror image of the human master.

What a rig logs is enough: line pressure and the fault flag judge the fault (raised or
not, at what pressure, how long after the pressure crossed sigma); the pressure-loop
column, when logged, adds the switch latency and marks the regulated window exactly
(else it starts at the fault). The crossing is noise-robust (analysis.crossing).
"""

from __future__ import annotations

import math

import numpy as np

from mrlab.validate.analysis import align, pearson_r, true_runs
from mrlab.validate.analysis.crossing import first_crossing
from mrlab.validate.checks.base import CheckDef, Context

LINES = ("line1", "line2", "line3")
# analysis parameters a spec file older than them (v1) does not set; v2 sets them
DEFAULTS = {"cross_smooth_s": 0.05, "cross_hysteresis_pa": 0.0, "cross_fit_s": 5.0, "max_cross_se_s": 0.0025}
OVERPRESSURE_BITS = 0b111  # bit i: line i+1 over-pressure (controller.proto)


def _first_on(ctx: Context, name: str, bits: int | None) -> tuple[float, float, int] | None:
    """(t on, t off or run end, value) of the first run where a state column is set."""
    t, v = ctx.sig(name)
    iv = np.nan_to_num(v).astype(np.int64)
    on = (iv & bits) != 0 if bits is not None else iv != 0
    runs = true_runs(on)
    if not len(runs):
        return None
    a, b = runs[0]
    # state topics may be logged on change only: on until the sample that clears it
    return float(t[a]), (float(t[b]) if b < t.size else ctx.span()[1]), int(iv[a])


def check_virtual_fixture(ctx: Context) -> None:
    lines = [ln for ln in LINES if ctx.has(ln)]
    if not lines:
        ctx.not_applicable_all(["line1|line2|line3"])
        return
    if not ctx.has("ctrl_fault") and not ctx.has("ctrl_pressure_loop"):
        ctx.not_applicable_all(["ctrl_fault|ctrl_pressure_loop"])
        return
    sigma = ctx.spec.constant("fault_sigma_pa")
    span = ctx.span()
    tp, _ = ctx.sig(lines[0])
    p_abs = np.max(np.abs(np.column_stack([ctx.sig(ln)[1] for ln in lines])), axis=1)
    fault = _first_on(ctx, "ctrl_fault", OVERPRESSURE_BITS) if ctx.has("ctrl_fault") else None
    loop = _first_on(ctx, "ctrl_pressure_loop", None) if ctx.has("ctrl_pressure_loop") else None
    # the ramp is usable up to the first reaction (after it the loop may pull |P| down)
    reactions = [r[0] for r in (fault, loop) if r is not None]
    end = min(reactions) if reactions else math.inf
    prm = {k: ctx.param(k, d) for k, d in DEFAULTS.items()}
    cross = first_crossing(tp, p_abs, sigma, smooth_s=prm["cross_smooth_s"], hysteresis=prm["cross_hysteresis_pa"],
                           fit_s=prm["cross_fit_s"], end_s=end)
    det: dict[str, object] = {"sigma_pa": sigma, "lines": lines, "fault_logged": ctx.has("ctrl_fault"),
                 "pressure_loop_logged": ctx.has("ctrl_pressure_loop")}
    if cross is not None:
        det.update({"t_cross_s": cross.t_s, "t_cross_se_s": cross.se_s, "cross_method": cross.method,
                    "t_cross_rough_s": cross.t_rough_s, "ramp_pa_s": cross.slope_per_s, "noise_sd_pa": cross.noise_sd,
                    "hysteresis_pa": cross.hysteresis, "fit_window_s": cross.fit_window_s,
                    "fit_residual_ratio": cross.fit_residual_ratio})
    if cross is None and not reactions:
        ctx.inconclusive_all(f"line pressure never rose through sigma = {sigma:.4g} Pa (filtered, with hysteresis) "
                             "and no fault was raised: the fixture was not exercised", span)
        return
    max_se = prm["max_cross_se_s"]
    timed = cross if cross is not None and cross.se_s <= max_se else None  # a crossing good enough to time from
    why_no_cross = (f"the line pressure had not risen through sigma (filtered, with hysteresis) by the first reaction "
                    f"at t = {end:.3f} s" if cross is None else
                    f"the crossing time is known only to +-{cross.se_s * 1e3:.3g} ms (> {max_se * 1e3:g} ms): "
                    "too noisy or too fast a rise to time it")

    if not ctx.has("ctrl_fault"):
        ctx.not_applicable_all(["ctrl_fault"], names=["fault_threshold", "fault_latency"])
    elif fault is None and cross is None:
        ctx.inconclusive_all("no fault raised and the line pressure never rose through sigma (filtered, with "
                             "hysteresis): the fault threshold was not exercised", span, names=["fault_threshold", "fault_latency"])
    elif fault is None:
        assert cross is not None  # the branch above took "no fault and no crossing"
        t_c = cross.t_s
        ctx.emit("fault_threshold", "fail", sigma, (t_c, span[1]),
                 f"|P| rose through sigma at t = {t_c:.3f} s but no over-pressure fault was raised", details=det)
        ctx.emit("fault_latency", "fail", math.nan, (t_c, span[1]), "no over-pressure fault was raised", details=det)
    else:
        t_f = fault[0]
        det.update({"t_fault_s": t_f, "fault_bits": fault[2], "t_fault_cleared_s": fault[1]})
        if cross is not None and cross.method.startswith("line fit") and cross.fit_window_s[0] <= t_f <= cross.fit_window_s[1] + 0.5:
            p_f, how = cross.value_at(t_f), "fitted ramp at the fault"
        else:
            i = max(0, int(np.searchsorted(tp, t_f, side="right")) - 1)
            p_f, how = float(np.max(p_abs[max(0, i - 1): i + 1])), "samples at the fault"
        det.update({"pressure_at_fault_pa": p_f, "pressure_at_fault_from": how})
        ctx.judge("fault_threshold", p_f, (min(t_f, cross.t_s) if cross is not None else t_f, t_f), details=det)
        if timed is not None:
            ctx.judge("fault_latency", t_f - timed.t_s, (min(timed.t_s, t_f), t_f), details=det)
        else:
            ctx.inconclusive("fault_latency", f"fault at t = {t_f:.3f} s but {why_no_cross}", (span[0], t_f), details=det)

    if not ctx.has("ctrl_pressure_loop"):
        ctx.not_applicable("switch_latency", ["ctrl_pressure_loop"])
    elif loop is None:
        t_ref = fault[0] if fault is not None else timed.t_s if timed is not None else None
        if t_ref is not None:
            ctx.emit("switch_latency", "fail", math.nan, (t_ref, span[1]),
                     "over-pressure, but no servo switched to the pressure loop", details=det)
    else:
        det.update({"t_switch_s": loop[0], "t_release_s": loop[1], "pressure_loop_bits": loop[2]})
        if timed is not None:
            ctx.judge("switch_latency", loop[0] - timed.t_s, (min(timed.t_s, loop[0]), loop[0]), details=det)
        else:
            ctx.inconclusive("switch_latency", f"pressure loop on at t = {loop[0]:.3f} s but {why_no_cross}",
                             (span[0], loop[0]), details=det)

    # the regulated window: the pressure loop's, else from the fault until it clears
    react = loop if loop is not None else fault
    if react is None:
        why = "no fault raised and no switch to the pressure loop: nothing regulated to judge"
        ctx.inconclusive_all(why, (cross.t_s if cross is not None else span[0], span[1]))
        return
    settle = ctx.param("settle_s")
    w = (react[0] + settle, react[1])
    det["regulated_window_from"] = "ctrl_pressure_loop" if loop is not None else "ctrl_fault"
    sel = (tp >= w[0]) & (tp <= w[1])
    if np.count_nonzero(sel) < 10:
        ctx.inconclusive("pressure_regulated", f"fixture active < {settle:g} s after its settle time: nothing settled to judge",
                         w, details=det)
    else:
        rms = float(np.sqrt(np.mean(p_abs[sel] ** 2)))
        ctx.judge("pressure_regulated", rms, w, details={**det, "max_pa": float(p_abs[sel].max())})

    pairs = [ax for ax in ("q1", "q2", "z") if ctx.has(f"master_{ax}", f"motor_{ax}")]
    if not pairs:
        ctx.not_applicable("motor_mirrors_human", ["master_q1..z with motor_q1..z"])
        return
    best = None
    for ax in pairs:
        t, h, m = align(*ctx.sig(f"master_{ax}"), *ctx.sig(f"motor_{ax}"))
        s = (t >= w[0]) & (t <= w[1])
        if np.count_nonzero(s) > 10 and np.ptp(h[s]) > 0:
            rng = float(np.ptp(h[s]))
            if best is None or rng > best[1]:
                best = (ax, rng, pearson_r(h[s], m[s]))
    if best is None:
        ctx.inconclusive("motor_mirrors_human", "the human master did not move in the fixture window", w, details=det)
    else:
        ctx.judge("motor_mirrors_human", best[2], w, details={**det, "axis": best[0], "human_range_m": best[1]})


CHECK = CheckDef(
    check_virtual_fixture,
    frozenset({"fault_threshold", "fault_latency", "switch_latency", "pressure_regulated", "motor_mirrors_human"}),
    needs=("line1|line2|line3", "ctrl_fault|ctrl_pressure_loop"),
    optional=("ctrl_pressure_loop", "master_q1..z", "motor_q1..z"),
    params=("settle_s",),
    constants=("fault_sigma_pa",),
)
