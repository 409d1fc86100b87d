"""Run accuracy cases through ingest and the validation engine; compare each verdict
with the case's truth; aggregate bias and spread per (kind, check, region)."""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from mrlab.accuracy.case import Case
from mrlab.accuracy.registry import generate
from mrlab.accuracy.rigcsv import run_from_upload
from mrlab.validate import Spec, Verdict, load_spec, validate_run


@dataclass
class Outcome:
    """One case's verdicts by check id, and how it compares with the truth."""

    case: Case
    verdicts: dict[str, Verdict]
    seconds: float
    error: str = ""  # ingest or engine error (a case that could not be run at all)

    def measured(self, check_id: str) -> float:
        v = self.verdicts.get(check_id)
        return v.value if v is not None and v.status in ("pass", "fail") else math.nan

    def problems(self) -> list[str]:
        """Every way this case misses its asserted expectations (empty: all met)."""
        out = [f"could not run: {self.error}"] if self.error else []
        for cid, exp in self.case.truth.items():
            if not exp.asserted:
                continue
            v = self.verdicts.get(cid)
            if v is None:
                out.append(f"{cid}: no verdict")
            elif v.status in ("inconclusive", "not_applicable"):
                out.append(f"{cid}: {v.status} ({v.reason}); truth {exp.value:.6g}")
            elif not exp.within(v.value):
                out.append(f"{cid}: measured {v.value:.6g}, truth {exp.value:.6g}, off by "
                           f"{v.value - exp.value:.3g} (tolerance {exp.tolerance:.3g})")
        for cid, st in self.case.status.items():
            v = self.verdicts.get(cid)
            got = v.status if v is not None else "missing"
            if got != st:
                out.append(f"{cid}: status {got}, expected {st}" + (f" ({v.reason})" if v is not None and v.reason else ""))
        for cid in self.case.must_not_pass:
            v = self.verdicts.get(cid)
            if v is not None and v.status == "pass":
                out.append(f"{cid}: passed on input that must not pass (value {v.value:.6g})")
        return out


def evaluate(case: Case, spec: Spec | None = None) -> Outcome:
    """Generate the case's log, ingest it and validate it under `spec` (latest if None)."""
    spec = spec or load_spec()
    t0 = time.perf_counter()
    sample = generate(case)
    try:
        run = run_from_upload(sample.data, sample.filename, sample.metadata)
        res = validate_run(run, spec)
    except Exception as exc:  # the report must show a case that breaks ingest or the engine
        return Outcome(case, {}, time.perf_counter() - t0, error=f"{type(exc).__name__}: {exc}")
    return Outcome(case, res.by_id(), time.perf_counter() - t0)


@dataclass
class Stat:
    """Errors of one estimator over one grid region."""

    kind: str
    check_id: str
    region: str
    unit: str
    relative: bool  # errors are relative to the truth (fractions)
    tolerances: list[float] = field(default_factory=list)  # per case (fractions when relative)
    asserted: list[bool] = field(default_factory=list)
    errors: list[float] = field(default_factory=list)
    within: int = 0
    inconclusive: list[str] = field(default_factory=list)  # reasons

    @property
    def tolerance(self) -> str:
        """The tolerance held to in this region ('a-b' when it varies by case)."""
        if not self.tolerances:
            return "-"

        def fmt(v: float) -> str:
            return f"{v * 100:.3g} %" if self.relative else _abs_tol(v, self.unit)

        lo, hi = min(self.tolerances), max(self.tolerances)
        out = fmt(lo) if math.isclose(lo, hi, rel_tol=1e-6) else f"{fmt(lo)}-{fmt(hi)}"
        if not any(self.asserted):
            out += " (not asserted)"
        elif not all(self.asserted):
            out += " (partly asserted)"
        return out

    @property
    def n(self) -> int:
        return len(self.errors) + len(self.inconclusive)

    def summary(self) -> dict[str, float]:
        e = np.asarray(self.errors)
        if e.size == 0:
            return {"bias": math.nan, "spread": math.nan, "max_abs": math.nan}
        return {"bias": float(e.mean()), "spread": float(e.std(ddof=1)) if e.size > 1 else 0.0,
                "max_abs": float(np.abs(e).max())}


def _abs_tol(tol: float, unit: str) -> str:
    k, u = {"m": (1e3, "mm"), "s": (1e3, "ms"), "rad": (180 / math.pi, "deg"), "1": (1.0, "")}.get(unit, (1.0, unit))
    return f"{tol * k:.3g} {u}".strip()


def aggregate(outcomes: Iterable[Outcome]) -> list[Stat]:
    """Per (kind, check, region): signed errors (relative where the truth has a relative
    tolerance), how many were within tolerance, and why any were inconclusive."""
    stats: dict[tuple[str, str, str], Stat] = {}
    for o in outcomes:
        for cid, exp in o.case.truth.items():
            key = (o.case.kind, cid, o.case.region)
            v = o.verdicts.get(cid)
            unit = v.unit if v is not None else ""
            st = stats.setdefault(key, Stat(o.case.kind, cid, o.case.region, unit, exp.relative()))
            st.tolerances.append(exp.tolerance / abs(exp.value) if exp.relative() else exp.tolerance)
            st.asserted.append(exp.asserted)
            if v is None or v.status in ("inconclusive", "not_applicable"):
                st.inconclusive.append(o.error or (v.reason if v is not None else "no verdict"))
                continue
            err = v.value - exp.value
            st.errors.append(err / abs(exp.value) if exp.relative() else err)
            st.within += int(exp.within(v.value))
    return sorted(stats.values(), key=lambda s: (s.kind, s.check_id, s.region))
