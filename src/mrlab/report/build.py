"""Assemble a Report from streamed catalog rows, pure: run entries and their matrix cells,
regressions, newly failing checks against the previous report, and per-rig trends of the
key metrics with their spec bands.

A regression is "passed before, fails now": a failing verdict whose check passed on the
same rig in an earlier run (out_of_spec), or a passing value that drifted from its
trailing median (drift). A failure with no earlier pass (a first run, a new rig, a
tightened spec) is listed apart, under `failing_without_history`: it is out of spec, but
nothing regressed."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from itertools import groupby

import numpy as np

from mrlab.report.content import Band, Report, RunEntry, Trend, TrendPoint
from mrlab.report.metrics import KEY_METRICS, KeyMetric, key_metric, matrix_column
from mrlab.report.regress import DriftRule, Regression, drift
from mrlab.store.catalog.nightly import RunRows
from mrlab.validate.verdict import STATUSES

# worst status wins a matrix cell; not_applicable only when nothing in the column applied
_RANK = {"not_applicable": -1, "pass": 0, "inconclusive": 1, "fail": 2}


def band_for(spec, check_id: str) -> Band | None:
    """The pass band of a verdict from its spec rule ('group.verdict[@topic]'), if any."""
    group, _, name = matrix_column(check_id).partition(".")
    g = spec.groups.get(group) if spec is not None else None
    rule = g.rules.get(name) if g is not None else None
    return None if rule is None else Band(rule.lo, rule.hi, rule.tolerance)


def run_entry(rows: RunRows, error: str | None = None, validated_now: bool = False) -> RunEntry:
    """A report row from a run's current validation (or the error that prevented one)."""
    if rows.overall is None:
        why = error or "no validation under this spec (validation did not run)"
        return RunEntry(rows.run_id, rows.rig, rows.kind, rows.start_ns, "error", error=why)
    cells: dict[str, str] = {}
    failing = []
    for check, status, *_ in rows.verdicts:
        col = matrix_column(check)
        if col not in cells or _RANK[status] >= _RANK[cells[col]]:
            cells[col] = status
        if status == "fail":
            failing.append(check)
    return RunEntry(rows.run_id, rows.rig, rows.kind, rows.start_ns, rows.overall, dict(rows.counts or {}),
                    cells, failing, validated_now)


def _fmt(v: float | None, unit: str | None) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.4g} {'' if unit in (None, '1') else unit}".strip()


def build_report(
    *,
    date: str,
    created_at: str,
    spec,
    spec_digest: str,
    since: str | None,
    previous_date: str | None,
    previous_failing: Iterable[tuple[str, str]],
    pages: Iterable[list[RunRows]],
    history: Iterable[tuple],
    errors: dict[str, str],
    validated: set[str],
    rule: DriftRule = DriftRule(),
    metrics: tuple[KeyMetric, ...] = KEY_METRICS,
    options: dict | None = None,
    viewer_base: str = "",
    first_passes: Callable[[set[tuple[str, str]]], dict[tuple[str, str], tuple[int, str]]] | None = None,
) -> Report:
    """The report over `pages` (runs it covers) and `history` (key-metric rows of
    iter_metric_history, grouped by rig and check, in time order). `first_passes` maps
    (rig, check) pairs to the (start_ns, run_id) of their earliest pass (store.catalog.nightly.first_passes);
    without it no failure has history."""
    runs: list[RunEntry] = []
    regressions: list[Regression] = []
    fails: list[Regression] = []
    columns: set[str] = set()
    counts = dict.fromkeys(STATUSES, 0)
    passing: set[tuple[str, str]] = set()
    for page in pages:
        for rows in page:
            e = run_entry(rows, errors.get(rows.run_id), rows.run_id in validated)
            runs.append(e)
            columns.update(e.cells)
            for check, status, value, thr, unit, reason in rows.verdicts:
                counts[status] = counts.get(status, 0) + 1
                if status == "pass":
                    passing.add((e.rig, check))
                elif status == "fail":
                    fails.append(Regression(e.run_id, e.rig, e.start_ns, check, "out_of_spec", value, thr,
                                            unit or "1", reason or f"{_fmt(value, unit)} is beyond {_fmt(thr, unit)}"))
    in_report = {r.run_id: r for r in runs}
    earliest = first_passes({(g.rig, g.check_id) for g in fails}) if first_passes and fails else {}
    without_history: list[Regression] = []
    for g in fails:
        first = earliest.get((g.rig, g.check_id))
        if first is not None and g.start_ns is not None and first[0] < g.start_ns:
            regressions.append(Regression(**(g.to_dict() | {
                "reason": f"{g.reason} (passed before: {first[1]})"})))
        else:
            without_history.append(Regression(**(g.to_dict() | {"kind": "no_history"})))

    trends: list[Trend] = []
    for (rig, check), grp in groupby(history, key=lambda r: (r[0], r[1])):
        m = key_metric(check, metrics)
        if m is None:
            continue
        pts = list(grp)
        values = np.array([np.nan if p[4] is None else p[4] for p in pts], dtype=np.float64)
        flags, med, rel = drift(values, rule, m.floor_si)
        trend = Trend(rig, check, m.label if check == m.check else f"{m.label} {check[len(m.check):]}",
                      pts[0][6] or "1", m.display_unit, m.scale, band_for(spec, check))
        for p, f, md, rl in zip(pts, flags, med, rel):
            _, _, start_ns, run_id, value, status, unit, thr = p
            if trend.band is None and thr is not None:
                trend.band = Band(-math.inf, thr) if value is None or value <= thr else Band(thr, math.inf)
            flagged = bool(f) and status == "pass" and run_id in in_report
            if flagged:
                regressions.append(Regression(
                    run_id, rig, start_ns, check, "drift", value, float(md), unit or "1",
                    f"{_fmt(value * m.scale, m.display_unit)} moved {100 * rl:.0f} % from the median "
                    f"{_fmt(float(md) * m.scale, m.display_unit)} of the preceding {rule.trailing} runs "
                    f"(limit {100 * rule.fraction:.0f} %)"))
            trend.points.append(TrendPoint(run_id, start_ns, value, status,
                                           None if not math.isfinite(md) else float(md),
                                           flagged or (status == "fail" and run_id in in_report)))
        trends.append(trend)

    prev = {(p[0], p[1]) for p in previous_failing}  # (rig, check id) pairs
    failing = {(r.rig, c) for r in runs for c in r.failing}
    regressions = [Regression(**(g.to_dict() | {"new": (g.rig, g.check_id) not in prev})) for g in regressions]
    regressions.sort(key=lambda g: (not g.new, g.kind != "out_of_spec", g.rig, g.check_id, g.start_ns or 0, g.run_id))
    without_history = [Regression(**(g.to_dict() | {"new": (g.rig, g.check_id) not in prev})) for g in without_history]
    without_history.sort(key=lambda g: (not g.new, g.rig, g.check_id, g.start_ns or 0, g.run_id))
    runs.sort(key=lambda r: (r.rig, r.start_ns or 0, r.run_id))
    return Report(
        date=date, created_at=created_at, spec_version=spec.version, spec_digest=spec_digest, since=since,
        previous_date=previous_date, runs=runs, columns=sorted(columns), regressions=regressions,
        newly_failing=sorted(failing - prev), still_failing=sorted(failing & prev),
        no_longer_failing=sorted((prev - failing) & passing), trends=trends, verdict_counts=counts,
        n_validated=len(validated), options=dict(options or {}), viewer_base=viewer_base,
        failing_without_history=without_history)
