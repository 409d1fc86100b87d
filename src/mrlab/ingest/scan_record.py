"""The scan's results as one JSON-ready record, kept in the run's metadata
(`scan_summary`) so the upload reply, `GET /api/v1/runs/{id}`, the CLI and the nightly
report read the same numbers. Pure.

The record carries `summary` (whatever `mrlab.scan.summary.summarise` returns, field for
field), every SNR method's figures with their ROIs, the phantom centre, the
geometry, which files were analysed, and the notes and warnings of the analysis."""

from __future__ import annotations

import math
from dataclasses import fields, is_dataclass
from typing import Any

import numpy as np


def plain(v: Any) -> Any:
    """Dataclasses, numpy values, tuples and mappings as JSON values; NaN/inf -> None.
    numpy arrays (masks, pixels) are left out: a record holds numbers, not images."""
    if is_dataclass(v) and not isinstance(v, type):
        return {f.name: plain(getattr(v, f.name)) for f in fields(v)
                if not isinstance(getattr(v, f.name), np.ndarray)}
    if isinstance(v, np.ndarray):
        return None
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {str(k): plain(x) for k, x in v.items() if not isinstance(x, np.ndarray)}
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    return v


def scanner_label(protocol) -> str:
    """'Manufacturer Model 1.5 T (station)': the scanner a QA trend belongs to."""
    parts = [protocol.manufacturer or "unknown manufacturer", protocol.model]
    if math.isfinite(protocol.field_strength_t):
        parts.append(f"{protocol.field_strength_t:g} T")
    station = getattr(protocol, "station", "")
    label = " ".join(p for p in parts if p)
    return f"{label} ({station})" if station and station.lower() not in ("anon", "anonymous") else label


def method_record(r) -> dict[str, Any]:
    """One SNR method: the SNR raw and normalised, the factor, and per ROI its mean
    (signal), noise SD and SNR, with the ROI boxes in pixels."""
    rois = [{"row0_px": x.row0, "col0_px": x.col0, "height_px": x.height, "width_px": x.width} for x in r.rois]
    per = [dict(roi, signal_mean=plain(float(m)), noise_sd=plain(float(sd)), snr=plain(float(s)))
           for roi, m, sd, s in zip(rois, r.signal_per_roi, r.noise_per_roi, r.snr_per_roi)]
    out = {"snr": plain(r.snr), "snr_normalised": plain(r.snr_normalised),
           "normalisation_factor": plain(r.normalisation_factor), "standard_error": plain(r.sem),
           "rois": per}
    if r.noise_rois:
        out["noise_rois"] = [{"row0_px": x.row0, "col0_px": x.col0, "height_px": x.height, "width_px": x.width}
                             for x in r.noise_rois]
    return out


def scan_record(analysis, baseline=None, *, warnings=(), notes=()) -> dict[str, Any]:
    """The record of one analysed configuration (and its comparison with `baseline`)."""
    from mrlab.scan import summarise

    p = analysis.protocol
    ph = analysis.phantom
    rec: dict[str, Any] = {
        "configuration": analysis.configuration,
        "scanner": scanner_label(p),
        "coil": getattr(p, "receive_coil", "") or "",
        "summary": plain(summarise(analysis, baseline)),
        "methods": {name: method_record(r) for name, r in analysis.snr.items()},
        "phantom": {"centre_row_px": plain(ph.centre_row), "centre_col_px": plain(ph.centre_col),
                    "shape": ph.shape, "threshold": plain(ph.threshold)},
        "geometry": None if analysis.geometry is None else {
            "extent_m": plain(analysis.geometry.extent_m),
            "repeatability_pct": plain(analysis.repeatability_pct())},
        "series": [{"series_uid": s.series_uid, "series_number": s.series_number, "description": s.description,
                    "images": list(s.sources)} for s in analysis.series],
        "analysed_slice": analysis.slice_index,
        "notes": list(notes) + list(analysis.notes),
        "warnings": list(warnings),
    }
    return rec
