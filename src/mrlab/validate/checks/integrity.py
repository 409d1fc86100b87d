"""Data integrity of every sample topic: sample rate and jitter, gaps, clock
monotonicity, non-finite values, sensor saturation (flat tops); and the clock offset
between streams (spread of their start and end times). Topics logged on change (the
spec's `on_change_topics`, e.g. /controller/state) are judged on order and values only,
and are left out of the clock offset."""

from __future__ import annotations

import numpy as np

from mrlab import topic_names
from mrlab.validate.analysis.timebase import ClockStats
from mrlab.validate.checks.base import CheckDef, Context
from mrlab.validate.stream import TopicSummary

NO_SATURATION_TOPICS = frozenset({topic_names.CONTROLLER_STATE})  # bit masks, not sensors
MIN_INTERVALS = 10  # an interval spread from fewer is no jitter figure
_Clock = tuple[float, float, np.ndarray, ClockStats]  # a topic's window, intervals and their figures


def _clock(ts: TopicSummary, gap_factor: float, last: list[_Clock]) -> ClockStats:
    """`ts.clock(gap_factor)`, or the previous topic's figures when its intervals and window
    are the very same (the topics of one table share its time column: ~25 ms of median and
    percentiles each on a 10-min run). `last` holds one topic's intervals at most, so a run
    read from its file keeps its bound."""
    dt = ts.intervals()
    if last and last[0][:2] == (ts.start_s, ts.end_s) and np.array_equal(last[0][2], dt):
        return last[0][3]
    cs = ts.clock(gap_factor, intervals=dt)
    last[:] = [(ts.start_s, ts.end_s, dt, cs)]
    return cs


def check_integrity(ctx: Context) -> None:
    """From the run's per-topic figures (`Context.digest()`): the same whether they were
    gathered block by block during the ingest or from the run read whole."""
    gap_factor = ctx.param("gap_factor")
    min_run = int(ctx.param("saturation_min_run"))
    starts, ends = {}, {}
    summ = ctx.digest()
    if not summ.topics:
        ctx.not_applicable_all(["any sample topic"])
        return
    on_change = set(ctx.param("on_change_topics"))
    clocks: list[_Clock] = []  # the previous topic's clock: topics sharing one (a table's) are measured once
    for topic, ts in summ.topics.items():  # sorted by topic
        sfx = f"@{topic}"
        win = (ts.start_s, ts.end_s) if ts.n else (float("nan"), float("nan"))
        bad = {k: c.n_nonfinite / c.n if c.n else 0.0 for k, c in ts.columns.items()}
        if topic in on_change:
            # state logged on change: only the clock's order and the values are judged
            bad_order = int(np.count_nonzero(ts.intervals() < 0))
            ctx.judge("monotonic", float(bad_order), win, details={"topic": topic, "n": ts.n, "on_change": True}, suffix=sfx)
            if bad:
                worst = max(bad, key=bad.__getitem__)
                ctx.judge("nonfinite", bad[worst], win, details={"topic": topic, "column": worst}, suffix=sfx)
            continue
        if ts.n < 3:
            for n in ("sample_rate", "jitter", "max_gap", "monotonic"):
                ctx.inconclusive(n, f"{topic} has {ts.n} samples", win, suffix=sfx)
            continue
        try:
            cs = _clock(ts, gap_factor, clocks)
        except ValueError as exc:
            ctx.emit("monotonic", "fail", float(ts.n), win, f"{topic}: {exc}", suffix=sfx)
            continue
        starts[topic], ends[topic] = cs.start_s, cs.end_s
        det = {"topic": topic, "n": cs.n, "dt_median_s": cs.dt_median_s, "n_gaps": cs.n_gaps}
        ctx.judge("sample_rate", cs.rate_hz, win, details=det, suffix=sfx)
        jdet = {**det, "jitter_mad": cs.jitter_mad, "jitter_p99": cs.jitter_p99, "n_intervals": cs.n_ordinary,
                "method": f"std of intervals <= {gap_factor:g} x median (gaps excluded) / median"}
        if cs.n_ordinary < MIN_INTERVALS:
            ctx.inconclusive("jitter", f"{topic}: only {cs.n_ordinary} ordinary intervals (< {MIN_INTERVALS}): "
                             "too few to measure a spread", win, value=cs.jitter, details=jdet, suffix=sfx)
        else:
            ctx.judge("jitter", cs.jitter, win, suffix=sfx, details=jdet)
        gw = ts.max_gap_window if cs.n_gaps else win
        ctx.judge("max_gap", cs.max_gap_s, gw, details=det, suffix=sfx)
        ctx.judge("monotonic", float(cs.n_nonmonotonic), win, details=det, suffix=sfx)
        if bad:
            worst = max(bad, key=bad.__getitem__)
            ctx.judge("nonfinite", bad[worst], win, details={"topic": topic, "column": worst, "per_column": bad}, suffix=sfx)
        if topic in NO_SATURATION_TOPICS or not ts.columns:
            continue
        sat = {k: summ.saturation(topic, k, min_run) for k in ts.columns}
        flagged = {k: s for k, s in sat.items() if s.saturated}
        if flagged:
            k = max(flagged, key=lambda c: flagged[c].fraction)
            s = flagged[k]
            ctx.judge("saturation", s.fraction, win, suffix=sfx,
                      details={"topic": topic, "column": k, "level": s.level, "longest_run": s.longest_run,
                               "columns": sorted(flagged)})
        else:
            ctx.judge("saturation", 0.0, win, suffix=sfx, details={"topic": topic})
    if len(starts) < 2:
        ctx.not_applicable("clock_offset", [], why="fewer than two sample streams to compare")
        return
    s0, e0 = float(np.median(list(starts.values()))), float(np.median(list(ends.values())))
    off = {k: max(abs(starts[k] - s0), abs(ends[k] - e0)) for k in starts}
    k = max(off, key=off.__getitem__)
    ctx.judge("clock_offset", off[k], ctx.span(),
              details={"worst_topic": k, "start_s": starts, "end_s": ends, "method": "spread of stream start/end times"})


CHECK = CheckDef(
    check_integrity,
    frozenset({"sample_rate", "jitter", "max_gap", "monotonic", "nonfinite", "saturation", "clock_offset"}),
    needs=("any sample topic",),
    params=("gap_factor", "on_change_topics", "saturation_min_run"),
)
