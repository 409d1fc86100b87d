"""Catalog rows as the plain JSON records the REST replies and the CLI print: one
definition shared by the ORM path (`mrlab.api.bodies.RunOut`, `store.catalog.validations`) and the
light stdlib-sqlite3 path (`store.catalog.lite`). Rows are read by attribute name."""

from __future__ import annotations

import json
from datetime import UTC, datetime
from typing import Any


def utc(value: datetime) -> datetime:
    """A catalog time as an aware UTC datetime: the catalog stores UTC, SQLite without the zone."""
    return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


def utc_json(value: datetime) -> str:
    """An RFC 3339 UTC time with `Z`, as pydantic writes an aware UTC datetime."""
    return utc(value).isoformat().replace("+00:00", "Z")


def scan_record(raw: str | None) -> dict | None:
    """The scan results record kept in run metadata (None if absent or unreadable)."""
    try:
        rec = json.loads(raw) if raw else None
    except ValueError:
        return None
    return rec if isinstance(rec, dict) else None


def run_record(run: Any) -> dict[str, Any]:
    """The fields of a run's REST record (`RunOut`), `created_at` still a datetime."""
    base = f"/api/v1/runs/{run.id}"
    dur = (run.end_ns - run.start_ns) / 1e9 if run.start_ns is not None and run.end_ns is not None else None
    meta = json.loads(run.metadata_json or "{}")
    scan = scan_record(meta.pop("scan_summary", None))
    return dict(
        id=run.id, source=run.source, rig=run.rig, kind=run.kind, kind_detected=bool(run.kind_detected),
        tubing_length_m=run.tubing_length_m, fluid=run.fluid, operator=run.operator, notes=run.notes,
        tags=sorted(t.tag for t in run.tags), simulated=bool(run.simulated), recovered=bool(run.recovered),
        start_ns=run.start_ns, end_ns=run.end_ns, duration_s=dur, message_count=run.message_count,
        mcap_bytes=run.mcap_bytes, verdict=run.verdict, spec_version=run.spec_version,
        created_at=run.created_at, metadata=meta, scan=scan,
        channels=[dict(topic=c.topic, schema_name=c.schema_name, message_encoding=c.message_encoding,
                       message_count=c.message_count, start_ns=c.start_ns, end_ns=c.end_ns)
                  for c in run.channels],
        links={"self": base, "mcap": f"{base}/mcap", "verdicts": f"{base}/verdicts",
               "topics": f"{base}/topics/{{topic}}", "viewer": f"{base}/viewer", "rrd": f"{base}/rrd"},
    )


def validation_dict(v: Any) -> dict:
    """A stored validation as plain JSON (the shape of `ValidationResult.to_dict`)."""
    return {
        "id": v.id,
        "run_id": v.run_id,
        "spec_version": v.spec_version,
        "spec_digest": v.spec_digest,
        "kind": v.kind,
        "kind_detected": bool(v.kind_detected),
        "detection_reason": v.detection_reason,
        "status": v.overall,
        "status_reason": v.status_reason,
        "counts": {"pass": v.n_pass, "fail": v.n_fail, "inconclusive": v.n_inconclusive,
                   "not_applicable": v.n_not_applicable or 0},
        "created_at": v.created_at.isoformat(),
        "verdicts": [
            {
                "check_id": r.check_id,
                "spec_ids": r.spec_ids.split(",") if r.spec_ids else [],
                "status": r.status,
                "value": r.value,
                "threshold": r.threshold,
                "unit": r.unit,
                "margin": r.margin,
                "window_start_s": r.window_start_s,
                "window_end_s": r.window_end_s,
                "reason": r.reason,
                "details": json.loads(r.details_json or "{}"),
            }
            for r in v.verdicts
        ],
    }


def run_json(run: Any) -> dict[str, Any]:
    """A run's REST record as JSON (what `RunOut.of(run).model_dump(mode="json")` gives)."""
    rec = run_record(run)
    rec["created_at"] = utc_json(rec["created_at"])
    return rec
