"""The nightly report's digital-twin section, pure: drift of a rig's fitted parameters over time: one trend per rig and
parameter from its twin runs' fits, each point flagged when it left the rig's own
history, so a change (air in a line shows as trapped air / compliance rising) is seen
before a spec fails.

A point is flagged when it differs from the median of the previous `window` estimates by
more than `z` combined standard errors (log space, its own and the median's, whose
spread is the history's) *and* by more than `min_rel` relative: both significant and
large enough to matter."""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from mrlab.report.content import Trend, TrendPoint
from mrlab.twin.params import BY_NAME

TRENDED = tuple(BY_NAME)  # the physical parameters (offsets and derived figures are not trended)


@dataclass(frozen=True)
class DriftRule:
    window: int = 5
    min_history: int = 2
    z: float = 3.0
    min_rel: float = 0.10


def twin_trends(rows: Iterable[tuple], rule: DriftRule = DriftRule()) -> list[Trend]:
    """Trends from (twin_run_id, real_start_ns, rig, twin metadata JSON) rows in time order."""
    series: dict[tuple[str, str], list[tuple[str, int, float, float]]] = {}
    units: dict[str, str] = {}
    for run_id, start_ns, rig, meta_json in rows:
        try:
            fit = json.loads(json.loads(meta_json or "{}").get("twin_fit", "null") or "null")
        except ValueError:
            continue
        if not isinstance(fit, dict):
            continue
        for e in fit.get("estimates", []):
            if e.get("name") not in TRENDED or not e.get("identifiable") or e.get("value") is None:
                continue
            v, se = float(e["value"]), float(e.get("se") or 0.0)
            if v > 0 and math.isfinite(v):
                series.setdefault((rig, e["name"]), []).append((run_id, int(start_ns or 0), v, se))
                units[e["name"]] = e.get("unit", "")
    out = []
    for (rig, name), pts in sorted(series.items()):
        t = Trend(rig=rig, check_id=f"twin.{name}", label=f"twin {name} ({BY_NAME[name].what})", unit=units[name],
                  display_unit=units[name], scale=1.0, band=None)
        hist: list[tuple[float, float]] = []
        for run_id, start_ns, v, se in pts:
            med, flagged = None, False
            prev = hist[-rule.window:]
            if len(prev) >= rule.min_history:
                logs = np.log([p[0] for p in prev])
                m = float(np.median(logs))
                spread = float(np.std(logs, ddof=1)) if len(prev) > 1 else 0.0
                se_ref = max(spread, float(np.median([p[1] for p in prev])))  # the history scatter or its intervals
                d = math.log(v) - m
                flagged = abs(d) > rule.z * math.hypot(se, se_ref) and abs(math.expm1(d)) > rule.min_rel
                med = math.exp(m)
            t.points.append(TrendPoint(run_id, start_ns, v, "drift" if flagged else "ok", med, flagged))
            hist.append((v, se))
        out.append(t)
    return out
