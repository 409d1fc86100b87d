"""The content of a nightly report, independent of its format: the runs judged with their
verdict cells, the regressions, what is newly failing, and per-rig trends of key metrics.
HTML, JSON and JUnit are renderings of this one value."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from mrlab.report.regress import Regression

RUN_STATUSES = ("pass", "fail", "inconclusive", "not_applicable", "error")


@dataclass
class RunEntry:
    """One run of the report: its overall status and the status of each matrix column."""

    run_id: str
    rig: str
    kind: str | None
    start_ns: int | None
    status: str  # pass | fail | inconclusive | error
    counts: dict[str, int] = field(default_factory=dict)
    cells: dict[str, str] = field(default_factory=dict)  # matrix column -> worst status
    failing: list[str] = field(default_factory=list)  # failing check_ids
    validated_now: bool = False  # computed by this report (not from the cache)
    error: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"run_id": self.run_id, "rig": self.rig, "kind": self.kind, "start_ns": self.start_ns,
                "status": self.status, "counts": self.counts, "cells": self.cells, "failing": self.failing,
                "validated_now": self.validated_now, "error": self.error}


@dataclass(frozen=True)
class Band:
    """Pass band of a metric in SI: [lo - tolerance, hi + tolerance], either side may be
    infinite; `threshold` alone when the spec file has no rule (scan checks)."""

    lo: float
    hi: float
    tolerance: float = 0.0

    @property
    def accept_lo(self) -> float:
        return self.lo - self.tolerance

    @property
    def accept_hi(self) -> float:
        return self.hi + self.tolerance

    def to_dict(self) -> dict[str, Any]:
        fin = lambda x: x if math.isfinite(x) else None  # noqa: E731
        return {"lo": fin(self.lo), "hi": fin(self.hi), "tolerance": self.tolerance}


@dataclass
class TrendPoint:
    run_id: str
    start_ns: int
    value: float | None
    status: str
    median: float | None = None
    flagged: bool = False


@dataclass
class Trend:
    """One key metric of one rig over time (oldest first)."""

    rig: str
    check_id: str
    label: str
    unit: str  # SI unit of the values
    display_unit: str
    scale: float
    band: Band | None
    points: list[TrendPoint] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {"rig": self.rig, "check_id": self.check_id, "label": self.label, "unit": self.unit,
                "display_unit": self.display_unit, "scale": self.scale,
                "band": self.band.to_dict() if self.band else None,
                "points": [p.__dict__ for p in self.points]}


@dataclass
class Report:
    """A whole nightly report."""

    date: str
    created_at: str
    spec_version: str
    spec_digest: str
    since: str | None  # ISO time after which runs were taken, None = every run
    previous_date: str | None
    runs: list[RunEntry]
    columns: list[str]
    regressions: list[Regression]
    newly_failing: list[tuple[str, str]]  # (rig, check_id)
    still_failing: list[tuple[str, str]]
    no_longer_failing: list[tuple[str, str]]
    trends: list[Trend]
    verdict_counts: dict[str, int]
    n_validated: int
    options: dict[str, Any]
    viewer_base: str = ""
    failing_without_history: list[Regression] = field(default_factory=list)  # out of spec, never passed before
    scan_trends: list[Trend] = field(default_factory=list)  # MR figures per scanner and coil (report.scan_section)
    twin_trends: list[Trend] = field(default_factory=list)  # fitted twin parameters per rig (report.twin_section)

    @property
    def run_counts(self) -> dict[str, int]:
        out = dict.fromkeys(RUN_STATUSES, 0)
        for r in self.runs:
            out[r.status] += 1
        return out

    @property
    def regression(self) -> bool:
        return bool(self.regressions)

    @property
    def errors(self) -> list[RunEntry]:
        return [r for r in self.runs if r.status == "error"]

    def viewer_url(self, run_id: str) -> str:
        return f"{self.viewer_base}/api/v1/runs/{run_id}/viewer"

    def failing_pairs(self) -> list[tuple[str, str]]:
        """Every (rig, check_id) failing in this report, sorted."""
        return sorted({(r.rig, c) for r in self.runs for c in r.failing})

    def to_dict(self) -> dict[str, Any]:
        return {
            "date": self.date,
            "created_at": self.created_at,
            "spec_version": self.spec_version,
            "spec_digest": self.spec_digest,
            "since": self.since,
            "previous_date": self.previous_date,
            "regression": self.regression,
            "summary": {"runs": self.run_counts, "verdicts": self.verdict_counts, "n_runs": len(self.runs),
                        "n_validated": self.n_validated, "n_regressions": len(self.regressions),
                        "n_failing_without_history": len(self.failing_without_history),
                        "newly_failing": [list(p) for p in self.newly_failing],
                        "still_failing": [list(p) for p in self.still_failing],
                        "no_longer_failing": [list(p) for p in self.no_longer_failing]},
            "regressions": [r.to_dict() | {"viewer": self.viewer_url(r.run_id)} for r in self.regressions],
            "failing_without_history": [r.to_dict() | {"viewer": self.viewer_url(r.run_id)}
                                        for r in self.failing_without_history],
            "columns": self.columns,
            "runs": [r.to_dict() | {"viewer": self.viewer_url(r.run_id)} for r in self.runs],
            "trends": [t.to_dict() for t in self.trends],
            "scan_trends": [t.to_dict() for t in self.scan_trends],
            "twin_trends": [t.to_dict() for t in self.twin_trends],
            "twin_drift": [{"rig": t.rig, "parameter": t.check_id, "run_id": p.run_id, "value": p.value, "median": p.median}
                           for t in self.twin_trends for p in t.points if p.flagged],
            "options": self.options,
        }
