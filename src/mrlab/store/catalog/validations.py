"""The validations repository: validation history in the catalog, one Validation per (run, spec version, spec
digest) with its verdict rows; the run keeps its latest overall verdict. Re-validating
under a new spec version adds history, never replaces it."""

from __future__ import annotations

import json

from sqlalchemy import select
from sqlalchemy.orm import Session, selectinload

from mrlab.errors import NotFound
from mrlab.store.catalog.tables import Run, Validation, VerdictRow

__all__ = ["cached_validation", "history", "save_validation"]


def save_validation(s: Session, run_id: str, result, spec_digest: str, meta_digest: str | None = None) -> Validation:
    """Store a `ValidationResult` (mrlab.validate) and update the run's latest verdict."""
    counts = result.counts()
    v = Validation(run_id=run_id, spec_version=result.spec_version, spec_digest=spec_digest,
                   meta_digest=meta_digest, kind=result.kind,
                   kind_detected=result.kind_detected, detection_reason=result.detection_reason,
                   overall=result.status, status_reason=result.status_reason, n_pass=counts["pass"], n_fail=counts["fail"],
                   n_inconclusive=counts["inconclusive"], n_not_applicable=counts["not_applicable"])
    for verdict in result.verdicts:
        d = verdict.to_dict()
        v.verdicts.append(VerdictRow(
            run_id=run_id, check_id=d["check_id"], spec_ids=",".join(d["spec_ids"]), status=d["status"],
            value=d["value"], threshold=d["threshold"], unit=d["unit"], margin=d["margin"],
            window_start_s=d["window_start_s"], window_end_s=d["window_end_s"], reason=d["reason"] or None,
            details_json=json.dumps(d["details"], sort_keys=True)))
    run = s.get(Run, run_id)
    if run is None:
        raise NotFound(f"no run {run_id!r}")
    s.add(v)
    run.verdict = result.status
    run.spec_version = result.spec_version
    if run.kind is None or run.kind_detected:
        run.kind, run.kind_detected = result.kind, result.kind_detected
    return v


def cached_validation(s: Session, run_id: str, spec_version: str, spec_digest: str,
                      meta_digest: str | None = None) -> Validation | None:
    """The newest validation of this run under exactly this spec text and (when given)
    this metadata digest, if any: a mended run is never served its old verdicts."""
    q = select(Validation).where(Validation.run_id == run_id, Validation.spec_version == spec_version,
                                 Validation.spec_digest == spec_digest)
    if meta_digest is not None:
        q = q.where(Validation.meta_digest == meta_digest)
    return s.scalar(
        q
        .options(selectinload(Validation.verdicts))
        .order_by(Validation.id.desc())
        .limit(1)
    )


def history(s: Session, run_id: str, spec_version: str | None = None) -> list[Validation]:
    """Every validation of a run, newest first."""
    q = select(Validation).where(Validation.run_id == run_id).options(selectinload(Validation.verdicts))
    if spec_version:
        q = q.where(Validation.spec_version == spec_version)
    return list(s.scalars(q.order_by(Validation.id.desc())).all())
