"""Fault-driven virtual fixture (C2): a line pressure beyond sigma raises the fault; the
motorized servos switch from position to pressure loop, regulating 0 gauge; the motor
master then moves as the mirror image of the human master."""

from __future__ import annotations

import numpy as np

from mrlab.validate.analysis import align, pearson_r, true_runs
from mrlab.validate.checks.base import NAN, CheckDef, Context

LINES = ("line1", "line2", "line3")
OVERPRESSURE_BITS = 0b111  # bit i: line i+1 over-pressure (controller.proto)


def check_virtual_fixture(ctx: Context) -> None:
    lines = [ln for ln in LINES if ctx.has(ln)]
    if not lines:
        ctx.inconclusive_all("missing signals: line1, line2, line3")
        return
    if not ctx.require("ctrl_fault", "ctrl_pressure_loop"):
        return
    sigma = ctx.spec.constant("fault_sigma_pa")
    tp, _ = ctx.sig(lines[0])
    p_abs = np.max(np.abs(np.column_stack([ctx.sig(ln)[1] for ln in lines])), axis=1)
    tf, fault = ctx.sig("ctrl_fault")
    tl, loop = ctx.sig("ctrl_pressure_loop")
    over = np.flatnonzero(p_abs > sigma)
    faulted = np.flatnonzero((fault.astype(np.int64) & OVERPRESSURE_BITS) != 0)
    switched = np.flatnonzero(loop.astype(np.int64) != 0)
    span = ctx.span()
    if over.size == 0 and faulted.size == 0:
        ctx.inconclusive_all(f"line pressure never exceeded sigma = {sigma:.4g} Pa: the fixture was not exercised", span)
        return
    t_cross = float(tp[over[0]]) if over.size else NAN
    det = {"sigma_pa": sigma, "t_cross_s": t_cross, "lines": lines}
    if faulted.size == 0:
        ctx.emit("fault_threshold", "fail", float(p_abs[over[0]]), (t_cross, span[1]),
                 f"|P| exceeded sigma at t = {t_cross:.3f} s but no over-pressure fault was raised", details=det)
        ctx.inconclusive_all("no fault raised", (t_cross, span[1]))
        return
    t_fault = float(tf[faulted[0]])
    i = max(0, int(np.searchsorted(tp, t_fault, side="right")) - 1)
    p_at_fault = float(np.max(p_abs[max(0, i - 1) : i + 1]))
    det.update({"t_fault_s": t_fault, "fault_bits": int(fault[faulted[0]]), "pressure_at_fault_pa": p_at_fault})
    ctx.judge("fault_threshold", p_at_fault, (min(t_fault, t_cross) if over.size else t_fault, t_fault), details=det)

    if switched.size == 0:
        ctx.emit("switch_latency", "fail", NAN, (t_fault, span[1]),
                 "the fault was raised but no servo switched to the pressure loop", details=det)
        ctx.inconclusive_all("no switch to the pressure loop", (t_fault, span[1]))
        return
    on_runs = true_runs(loop.astype(np.int64) != 0)
    a, b = on_runs[0]
    # the loop is on from sample a until the next sample that switches it off (state
    # topics may be logged on change only), else to the end of the run
    t_switch, t_release = float(tl[a]), (float(tl[b]) if b < tl.size else span[1])
    det.update({"t_switch_s": t_switch, "t_release_s": t_release, "pressure_loop_bits": int(loop[a])})
    t_ref = t_cross if np.isfinite(t_cross) else t_fault
    ctx.judge("switch_latency", t_switch - t_ref, (t_ref, t_switch), details=det)

    settle = ctx.param("settle_s")
    w = (t_switch + settle, t_release)
    sel = (tp >= w[0]) & (tp <= w[1])
    if np.count_nonzero(sel) < 10:
        ctx.inconclusive("pressure_regulated", f"pressure loop active < {settle:g} s: nothing settled to judge", w, details=det)
    else:
        rms = float(np.sqrt(np.mean(p_abs[sel] ** 2)))
        ctx.judge("pressure_regulated", rms, w, details={**det, "max_pa": float(p_abs[sel].max())})

    best = None
    for ax in ("q1", "q2", "z"):
        if ctx.has(f"master_{ax}", f"motor_{ax}"):
            t, h, m = align(*ctx.sig(f"master_{ax}"), *ctx.sig(f"motor_{ax}"))
            s = (t >= w[0]) & (t <= w[1])
            if np.count_nonzero(s) > 10 and np.ptp(h[s]) > 0:
                rng = float(np.ptp(h[s]))
                if best is None or rng > best[1]:
                    best = (ax, rng, pearson_r(h[s], m[s]))
    if best is None:
        ctx.inconclusive("motor_mirrors_human", "no human master motion with motor master signals in the fault window", w, details=det)
    else:
        ctx.judge("motor_mirrors_human", best[2], w, details={**det, "axis": best[0], "human_range_m": best[1]})


CHECK = CheckDef(
    check_virtual_fixture,
    frozenset({"fault_threshold", "switch_latency", "pressure_regulated", "motor_mirrors_human"}),
    needs=("line1|line2|line3", "ctrl_fault", "ctrl_pressure_loop"),
    optional=("master_q1..z", "motor_q1..z"),
    params=("settle_s",),
    constants=("fault_sigma_pa",),
)
