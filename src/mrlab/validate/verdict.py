"""Verdicts: one check's outcome with its evidence (value, threshold, margin, window),
and the result of validating a run. Fields match `mrlab.Verdict` in
schemas/mrlab/events.proto; `details` carries extra measured numbers.

Statuses: `pass`, `fail`; `inconclusive` (the data is there but cannot decide, the
reason says why); `not_applicable` (the run lacks the signals the check reads, the
reason names them). A run passes when every applicable verdict passed."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

Status = Literal["pass", "fail", "inconclusive", "not_applicable"]
STATUSES = ("pass", "fail", "inconclusive", "not_applicable")
RUN_VERDICTS = ("pass", "fail", "inconclusive")  # a run's overall status (never not_applicable)
_NAN = float("nan")


def _plain(v: Any) -> Any:
    """numpy scalars/arrays and tuples -> JSON-friendly Python values."""
    if hasattr(v, "tolist"):
        return v.tolist()
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v


@dataclass
class Verdict:
    """One check result. `margin` is signed: positive means inside spec, by that much."""

    check_id: str
    spec_ids: tuple[str, ...]
    status: Status
    value: float = _NAN
    threshold: float = _NAN
    unit: str = "1"
    margin: float = _NAN
    window_start_s: float = _NAN
    window_end_s: float = _NAN
    reason: str = ""
    spec_version: str = ""
    details: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, got {self.status!r}")
        if self.status != "pass" and not self.reason:
            raise ValueError(f"{self.check_id}: a {self.status} verdict needs a reason")
        self.spec_ids = tuple(self.spec_ids)
        for name in ("value", "threshold", "margin", "window_start_s", "window_end_s"):
            setattr(self, name, float(getattr(self, name)))

    def message_fields(self) -> dict[str, Any]:
        """Exactly the `mrlab.Verdict` protobuf fields (NaN where not measured)."""
        return {
            "check_id": self.check_id,
            "spec_ids": list(self.spec_ids),
            "status": self.status,
            "value": self.value,
            "threshold": self.threshold,
            "unit": self.unit,
            "margin": self.margin,
            "window_start_s": self.window_start_s,
            "window_end_s": self.window_end_s,
            "reason": self.reason,
            "spec_version": self.spec_version,
        }

    def to_dict(self) -> dict[str, Any]:
        """Message fields plus `details`; NaN becomes None so the result is valid JSON."""
        out = {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in self.message_fields().items()}
        out["details"] = _clean(_plain(self.details))
        return out


def _clean(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_clean(x) for x in v]
    return v


@dataclass
class ValidationResult:
    """All verdicts of one run under one spec version, and how its kind was decided."""

    kind: str
    kind_detected: bool
    detection_reason: str
    spec_version: str
    verdicts: list[Verdict]
    own_groups: tuple[str, ...] = ()  # the spec groups that name this kind (its protocol's checks)

    @property
    def status(self) -> Status:
        return overall_status(self.verdicts, self.own_groups)[0]

    @property
    def status_reason(self) -> str:
        return overall_status(self.verdicts, self.own_groups)[1]

    def counts(self) -> dict[str, int]:
        return {s: sum(v.status == s for v in self.verdicts) for s in STATUSES}

    def by_id(self) -> dict[str, Verdict]:
        return {v.check_id: v for v in self.verdicts}

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "kind_detected": self.kind_detected,
            "detection_reason": self.detection_reason,
            "spec_version": self.spec_version,
            "status": self.status,
            "status_reason": self.status_reason,
            "counts": self.counts(),
            "verdicts": [v.to_dict() for v in self.verdicts],
        }


def overall_status(verdicts: list[Verdict], own_groups: tuple[str, ...] = ()) -> tuple[Status, str]:
    """(status, why) of a run: fail if any verdict fails; else inconclusive if any
    applicable one is, or if nothing applied, or if none of the kind's own checks
    (`own_groups`) applied; else pass. not_applicable verdicts never count against it."""
    applicable = [v for v in verdicts if v.status != "not_applicable"]
    n_na = len(verdicts) - len(applicable)
    na = f"; {n_na} not applicable" if n_na else ""
    fails = [v.check_id for v in applicable if v.status == "fail"]
    if fails:
        return "fail", f"{len(fails)} failed: {', '.join(fails[:5])}{' ...' if len(fails) > 5 else ''}{na}"
    inc = [v.check_id for v in applicable if v.status == "inconclusive"]
    if inc:
        return "inconclusive", f"{len(inc)} inconclusive: {', '.join(inc[:5])}{' ...' if len(inc) > 5 else ''}{na}"
    if not applicable:
        return "inconclusive", "no check applied to this run's signals" + na
    if own_groups and not any(v.check_id.split(".", 1)[0] in own_groups for v in applicable):
        return "inconclusive", (f"none of the kind's own checks ({', '.join(own_groups)}) applied: "
                                "the run lacks its protocol's signals" + na)
    return "pass", f"all {len(applicable)} applicable checks passed{na}"
