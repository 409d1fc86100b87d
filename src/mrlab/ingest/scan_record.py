"""The scan's results as one JSON-ready record, kept in the run's metadata
(`scan_summary`) so the upload reply, `GET /api/v1/runs/{id}`, the CLI, the dashboard and
the nightly report read the same numbers. Pure.

The record is `mrlab.scan.summary.scan_report(...).as_json()` (its docstring documents
every field: per image and per pair SNR by each method, stored and rescaled, ROI means
and SDs, centres, normalisation factors, geometry, ACR figures), plus what the upload
adds: the scanner and coil the QA trends group by, the warnings (duplicates, by name)
and the notes on how the files were arranged."""

from __future__ import annotations

import math
from typing import Any

from mrlab.scan.summary import scan_report


def scanner_label(protocol) -> str:
    """'Manufacturer Model 1.5 T (station)': the scanner a QA trend belongs to
    (anonymised station names such as 'Anon' are left out)."""
    parts = [protocol.manufacturer or "unknown manufacturer", protocol.model]
    if math.isfinite(protocol.field_strength_t):
        parts.append(f"{protocol.field_strength_t:g} T")
    station = getattr(protocol, "station", "")
    label = " ".join(p for p in parts if p)
    return f"{label} ({station})" if station and station.lower() not in ("anon", "anonymous", "anonymized") else label


def scan_record(analysis, baseline=None, *, warnings=(), notes=()) -> dict[str, Any]:
    """The record of one analysed configuration (and its comparison with `baseline`)."""
    rec = dict(scan_report(analysis, baseline).as_json())
    rec["scanner"] = scanner_label(analysis.acquisition)
    rec["coil"] = getattr(analysis.acquisition, "receive_coil", "") or ""
    rec["warnings"] = list(warnings)
    rec["notes"] = list(notes) + list(rec.get("notes") or [])
    return rec
