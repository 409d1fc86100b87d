"""Motion transmission on the angulation axes (A1-A4), from a bidirectional staircase.

The master staircase is segmented into holds; per direction (compression = master moving
in +q, pushing fluid into the line; tension = -q) the settled slave levels are fitted
against the master levels (slope and Pearson r, both reported against the 1-1 line); at
each reversal the dead zone is the master travel the slave needs before it moves, taken
from the settled holds (immune to the line's delay); holds give the line pressure and
the holding force P x A_s. Gates: too few steps, steps too large for the protocol, too
few holds per direction, no reversal, and a line pressure that never rises out of its
noise (a sensor not connected) are inconclusive.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mrlab.validate.analysis import Staircase, align, line_fit, segment_staircase, settled_mean
from mrlab.validate.analysis.excitation import noise_sigma
from mrlab.validate.checks.base import NAN, CheckDef, Context, pick_axis

LINE_OF_AXIS = {"q1": "line1", "q2": "line2", "z": "line3"}
PRESSURE_SNR = 5.0  # hold pressure peaks within this many noise sigma: the line shows no response


@dataclass(frozen=True)
class DeadZone:
    """Dead zone at one reversal: master travel before the slave follows (m)."""

    reversal_plateau: int
    t_s: float
    dead_zone_m: float
    lower_bound: bool  # the slave never followed within the run: value is a lower bound
    method: str


def dead_zones(
    st: Staircase, master: np.ndarray, slave: np.ndarray, *, engage_m: float, tail: float = 0.5
) -> list[DeadZone]:
    """Dead zone after each reversal of a segmented staircase.

    With settled master/slave levels M_p, S_p and the turning hold k, the travels in the
    new direction d are A = d (M_p - M_k), B = d (S_p - S_k). The slave is engaged where
    B > engage_m; the dead zone is the master travel at which the slave's line through the
    engaged holds crosses zero (x-intercept of B on A), or A - B at the single engaged hold.
    """
    m = np.array([settled_mean(master, p, tail=tail) for p in st.plateaus])
    s = np.array([settled_mean(slave, p, tail=tail) for p in st.plateaus])
    out = []
    for i in range(len(st.runs) - 1):
        k = st.runs[i].last
        nxt = st.runs[i + 1]
        if nxt.first != k:
            continue
        d = nxt.direction
        a = d * (m[k + 1 : nxt.last + 1] - m[k])
        b = d * (s[k + 1 : nxt.last + 1] - s[k])
        eng = np.flatnonzero(b > engage_m)
        t = st.plateaus[k].t_end_s
        if eng.size == 0:
            out.append(DeadZone(k, t, float(a.max()) if a.size else NAN, True, "never engaged"))
            continue
        e = eng[:5]  # the first engaged holds: where the play was just taken up
        if e.size >= 2 and np.ptp(a[e]) > 0:
            f = np.polyfit(a[e], b[e], 1)
            if f[0] > 0.5:
                out.append(DeadZone(k, t, float(-f[1] / f[0]), False, "x-intercept of engaged holds"))
                continue
        j = int(eng[0])
        out.append(DeadZone(k, t, float(a[j] - b[j]), False, "first engaged hold"))
    return out


def check_motion_transmission(ctx: Context) -> None:
    axis = pick_axis(ctx)
    if axis is None or not ctx.require(f"master_{axis}", f"slave_{axis}"):
        if axis is None:
            ctx.not_applicable_all(["master_q1|master_q2"])
        return
    tm, xm = ctx.sig(f"master_{axis}")
    ts, xs = ctx.sig(f"slave_{axis}")
    t, m, s = align(tm, xm, ts, xs)
    st = segment_staircase(
        t, m,
        min_step=ctx.param("min_step_m"),
        speed_tol=ctx.param("speed_tol_m_s"),
        min_hold_s=ctx.param("min_hold_s"),
        smooth_s=ctx.param("smooth_s"),
    )
    win = (float(t[0]), float(t[-1]))
    if len(st.steps) < ctx.param("min_steps") or not st.runs:
        ctx.inconclusive_all(f"no staircase on master_{axis}: {len(st.steps)} steps found, need {ctx.param('min_steps')}", win)
        return
    med_step = float(np.median([abs(k.size) for k in st.steps]))
    if med_step > ctx.param("max_step_m"):
        ctx.inconclusive_all(f"no staircase on master_{axis}: steps of {med_step * 1e3:.3g} mm, "
                             f"more than {ctx.param('max_step_m') * 1e3:g} mm", win)
        return
    tail = ctx.param("settle_tail")
    mlev = np.array([settled_mean(m, p, tail=tail) for p in st.plateaus])
    slev = np.array([settled_mean(s, p, tail=tail) for p in st.plateaus])
    comp_sign = int(ctx.param("compression_sign"))
    base = {"axis": axis, "n_plateaus": len(st.plateaus), "n_reversals": len(st.reversals)}

    for direction, label in ((comp_sign, "compression"), (-comp_sign, "tension")):
        runs = [r for r in st.runs if r.direction == direction]
        idx = sorted({p for r in runs for p in range(r.first, r.last + 1)})
        if len(idx) < 3:
            for n in (f"slope_{label}", f"pearson_{label}"):
                ctx.inconclusive(n, f"fewer than 3 holds in the {label} direction", win)
            continue
        w = (st.plateaus[runs[0].first].t_start_s, st.plateaus[runs[-1].last].t_end_s)
        f = line_fit(mlev[idx], slev[idx])
        det = {**base, "slope": f.slope, "intercept_m": f.intercept, "pearson_r": f.r,
               "rms_from_identity_m": f.rms_from_identity, "n_holds": len(idx)}
        ctx.judge(f"slope_{label}", f.slope, w, details=det)
        ctx.judge(f"pearson_{label}", f.r, w, details=det)

    dz = dead_zones(st, m, s, engage_m=ctx.param("engage_m"), tail=tail)
    if not dz:
        ctx.inconclusive("dead_zone", "no reversal in the staircase", win, details=base)
    else:
        worst = max(dz, key=lambda z: z.dead_zone_m)
        k = worst.reversal_plateau
        w = (st.plateaus[k].t_start_s, next(st.plateaus[r.last].t_end_s for r in st.runs if r.first == k))
        det = {**base, "per_reversal_m": [z.dead_zone_m for z in dz], "reversal_t_s": [z.t_s for z in dz],
               "mean_m": float(np.mean([z.dead_zone_m for z in dz])), "method": worst.method,
               "lower_bound": worst.lower_bound}
        reason = "slave never followed after the reversal: value is a lower bound" if worst.lower_bound else ""
        ctx.judge("dead_zone", worst.dead_zone_m, w, details=det, reason=reason)

    line = LINE_OF_AXIS[axis]
    names = ["hold_pressure_peak", "hold_pressure_settled", "holding_force"]
    if not ctx.require(line, names=names):
        return
    tp, p = ctx.sig(line)
    area = ctx.spec.constant("angulation_piston_area_m2")
    peaks, settled = [], []
    t_prev_end = np.array([q.t_end_s for q in st.plateaus[:-1]])
    t_start = np.array([q.t_start_s for q in st.plateaus[1:]])
    t_end = np.array([q.t_end_s for q in st.plateaus[1:]])
    i_move = np.searchsorted(tp, t_prev_end, side="right")
    i_hold = np.searchsorted(tp, t_start, side="left")
    i_end = np.searchsorted(tp, t_end, side="right")
    for a, h, b in zip(i_move, i_hold, i_end):
        # the peak over the move into the hold and the hold; the settled value at its end
        if b - h < 3:
            continue
        peaks.append(float(np.max(np.abs(p[a:b]))))
        ph = p[h:b]
        n_tail = max(1, int(ph.size * tail))
        settled.append(float(abs(np.mean(ph[-n_tail:]))))
    if not peaks:
        ctx.inconclusive_all(f"no {line} samples inside the holds", win, names=names)
        return
    sig = noise_sigma(p)
    if np.median(peaks) < PRESSURE_SNR * sig:
        ctx.inconclusive_all(f"{line} does not respond to the moves: median peak {np.median(peaks):.3g} Pa is within "
                             f"{PRESSURE_SNR:g} noise sigma ({sig:.3g} Pa) (sensor not connected?)", win, names=names)
        return
    det = {**base, "line": line, "holds": len(peaks), "piston_area_m2": area,
           "peak_max_pa": max(peaks), "settled_max_pa": max(settled)}
    ctx.judge("hold_pressure_peak", float(np.median(peaks)), win, details=det)
    ctx.judge("hold_pressure_settled", float(np.median(settled)), win, details=det)
    ctx.judge("holding_force", float(np.median(settled)) * area, win,
              details={**det, "stiction_force_n": float(np.median(peaks)) * area})


CHECK = CheckDef(
    check_motion_transmission,
    frozenset({"slope_compression", "slope_tension", "pearson_compression", "pearson_tension",
               "dead_zone", "hold_pressure_peak", "hold_pressure_settled", "holding_force"}),
    needs=("master_q1|master_q2", "slave_q1|slave_q2"),
    optional=("line1|line2",),
    params=("compression_sign", "engage_m", "max_step_m", "min_hold_s", "min_step_m", "min_steps", "settle_tail",
            "smooth_s", "speed_tol_m_s"),
    constants=("angulation_piston_area_m2",),
)
