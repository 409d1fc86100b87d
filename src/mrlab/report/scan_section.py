"""The nightly report's MR section, pure: per scanner and coil, trends of what the scan
results record (run metadata `scan_summary`) holds: the SNR the checks use, each image's
phantom lengths, and for ACR series hazen's geometric accuracy lengths, uniformity (PIU)
and ghosting (PSG), each against its acceptance band where one exists.

Bands are the ACR large-phantom acceptance criteria (ACR MRI QC manual, 2015, and the
2022 Large Phantom Test Guidance): lengths 190 +- 2 mm, PIU >= 87.5 % below 3 T and
>= 82 % at 3 T, PSG <= 2.5 %. SNR and a non-ACR phantom's lengths have no universal band:
they trend against their own history, points carry no pass/fail."""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from mrlab.report.content import Band, Trend, TrendPoint
from mrlab.scan.acr.mask import NOMINAL_DIAMETER_MM

ACR_LENGTH_TOLERANCE_MM = 2.0
ACR_PIU_MIN_PCT = 87.5  # below 3 T
ACR_PIU_MIN_PCT_3T = 82.0
ACR_PSG_MAX_PCT = 2.5
_LENGTH_BAND = Band(NOMINAL_DIAMETER_MM, NOMINAL_DIAMETER_MM, ACR_LENGTH_TOLERANCE_MM)


@dataclass(frozen=True)
class ScanValue:
    """One figure of one scan: key (trend identity), label, value in `unit`, its band."""

    key: str
    label: str
    value: float
    unit: str
    band: Band | None = None


def _num(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def piu_band(field_strength_t: float | None) -> Band:
    """The PIU acceptance band for a field strength (3 T and above: 82 %, else 87.5 %)."""
    lo = ACR_PIU_MIN_PCT_3T if field_strength_t is not None and field_strength_t >= 2.5 else ACR_PIU_MIN_PCT
    return Band(lo, math.inf)


def scan_values(record: dict, field_strength_t: float | None = None) -> list[ScanValue]:
    """The trended figures of one scan record (missing ones left out)."""
    out: list[ScanValue] = []

    def add(key, label, v, unit, band=None):
        f = _num(v)
        if f is not None:
            out.append(ScanValue(key, label, f, unit, band))

    cfg = record.get("configuration") or "?"
    summary = record.get("summary") or {}
    method = record.get("checks_snr_method") or summary.get("method") or "?"
    add(f"snr.{method}.{cfg}", f"SNR, {method} ({cfg})", summary.get("snr"), "1")
    add(f"snr_normalised.{method}.{cfg}", f"normalised SNR, {method} ({cfg})", summary.get("snr_normalised"), "1")
    geo = record.get("geometry") or {}
    for axis, v in (geo.get("lengths_mm") or {}).items():
        add(f"length.{axis}.{cfg}", f"phantom length {axis} ({cfg})", v, "mm")
    acr = record.get("acr") or {}
    ga = acr.get("geometric_accuracy") or {}
    for sl in ("slice1", "slice5"):
        for part in ("horizontal", "vertical", "diagonal_sw", "diagonal_se"):
            add(f"acr.{sl}.{part}", f"ACR {sl.replace('slice', 'slice ')} {part.replace('_', ' ')} length",
                (ga.get(sl) or {}).get(f"{part}_mm"), "mm", _LENGTH_BAND)
    add("acr.uniformity", "ACR uniformity (PIU)", (acr.get("uniformity") or {}).get("piu_pct"), "%",
        piu_band(field_strength_t))
    add("acr.ghosting", "ACR ghosting (PSG)", (acr.get("ghosting") or {}).get("psg_pct"), "%",
        Band(-math.inf, ACR_PSG_MAX_PCT))
    add("acr.snr", "ACR SNR (smoothed)", ((acr.get("snr") or {}).get("smoothed") or {}).get("snr"), "1")
    return out


def _status(v: ScanValue) -> str:
    if v.band is None:
        return "measured"  # no band: drawn neutral (black), never a pass or a failure
    return "pass" if v.band.accept_lo <= v.value <= v.band.accept_hi else "fail"


def scan_trends(rows: Iterable[tuple[str, int | None, str | None]]) -> list[Trend]:
    """Trends per (scanner, coil) and figure from (run_id, start_ns, metadata_json) rows in
    time order; runs without a results record are skipped."""
    trends: dict[tuple[str, str], Trend] = {}
    for run_id, start_ns, meta_json in rows:
        if start_ns is None:
            continue
        try:
            meta = json.loads(meta_json or "{}")
            record = json.loads(meta.get("scan_summary") or "null")
        except ValueError:
            continue
        if not isinstance(record, dict):
            continue
        try:
            strength = _num(json.loads(meta.get("scan_protocol") or "{}").get("field_strength_t"))
        except (ValueError, AttributeError):
            strength = None
        group = f"{record.get('scanner') or 'unknown scanner'} / coil {record.get('coil') or 'unnamed'}"
        for v in scan_values(record, strength):
            t = trends.get((group, v.key))
            if t is None:
                t = trends[(group, v.key)] = Trend(group, v.key, v.label, v.unit, v.unit, 1.0, v.band)
            t.points.append(TrendPoint(run_id, int(start_ns), v.value, _status(v), flagged=_status(v) == "fail"))
    return [trends[k] for k in sorted(trends)]
