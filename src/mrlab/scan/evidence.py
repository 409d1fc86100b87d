"""What the M1-M3 checks read of a scan analysis, as a small record kept in the run's
MCAP (`mrlab.ScanEvidence`, inside the /scanner/summary message): the configuration,
the analysed series' protocol and first file, the SNR results by method with their ROIs,
the phantom geometry and its repeat, and the notes. A validation rebuilds it from the
run file (`from_message`) instead of parsing the DICOM upload again; the checks
(`scan.checks`) take either it or the full `ScanAnalysis`. Pure: no protobuf import
(messages are read and built by their field names)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

from mrlab.scan.acquisition import Acquisition
from mrlab.scan.distortion import PhantomGeometry, distortion_pct
from mrlab.scan.phantom import Roi
from mrlab.scan.series import ScanAnalysis
from mrlab.scan.snr import SnrResult

EVIDENCE_VERSION = 1  # 0 (the field absent): a file written before the evidence was kept


@dataclass(frozen=True)
class EvidenceSeries:
    """The analysed series as the checks see it: its uid, protocol and files (the first
    only: the messages that compare two scans name it)."""

    series_uid: str
    acquisition: Acquisition
    sources: tuple[str, ...]


@dataclass(frozen=True)
class ScanEvidence:
    """One configuration's analysis reduced to what the checks read (the same attribute
    names as `ScanAnalysis`, so `scan.checks` takes either)."""

    configuration: str
    acquisition: Acquisition
    series: tuple[EvidenceSeries, ...]
    snr: dict[str, SnrResult]
    geometry: PhantomGeometry | None
    repeat_geometry: PhantomGeometry | None = None
    notes: tuple[str, ...] = field(default=())

    def repeatability_pct(self) -> dict[str, float]:
        """|extent difference| between the two repeats, % per axis (empty without a pair)."""
        if self.geometry is None or self.repeat_geometry is None:
            return {}
        return {a: abs(v) for a, v in distortion_pct(self.repeat_geometry, self.geometry).items()}


def evidence_of(analysis: ScanAnalysis) -> ScanEvidence:
    """The evidence of a full analysis (what ingest writes)."""
    first = analysis.series[0]
    return ScanEvidence(analysis.configuration, analysis.acquisition,
                        (EvidenceSeries(first.series_uid, first.acquisition, first.sources[:1]),),
                        dict(analysis.snr), analysis.geometry, analysis.repeat_geometry, tuple(analysis.notes))


# -- to the message's fields ----------------------------------------------------------

def _roi(r: Roi) -> dict[str, int]:
    return {"row0_px": int(r.row0), "col0_px": int(r.col0), "height_px": int(r.height), "width_px": int(r.width)}


def _snr(r: SnrResult) -> dict[str, Any]:
    return {"method": r.method, "snr": float(r.snr), "snr_per_roi": [float(v) for v in r.snr_per_roi],
            "signal_per_roi": [float(v) for v in r.signal_per_roi],
            "noise_per_roi": [float(v) for v in r.noise_per_roi], "rois": [_roi(x) for x in r.rois],
            "noise_rois": [_roi(x) for x in r.noise_rois], "normalisation_factor": float(r.normalisation_factor)}


def _geometry(g: PhantomGeometry) -> dict[str, Any]:
    out: dict[str, Any] = {
        "extent": [{"axis": a, "length_m": float(v)} for a, v in g.extent_m.items()],
        "horizontal_axis": g.horizontal_axis, "vertical_axis": g.vertical_axis,
        "edges": [{"axis": a, "first_px": float(e[0]), "last_px": float(e[1])} for a, e in g.edges_px.items()],
        "hazen_length": [{"axis": a, "length_m": float(v)} for a, v in g.hazen_length_m.items()],
        "has_centre": g.centre_px is not None}
    if g.centre_px is not None:
        out["centre_row_px"], out["centre_col_px"] = int(g.centre_px[0]), int(g.centre_px[1])
    return out


def _acquisition(p: Acquisition) -> dict[str, Any]:
    d = asdict(p)
    row_m, col_m = d.pop("pixel_spacing_m")
    d.update(pixel_spacing_row_m=float(row_m), pixel_spacing_col_m=float(col_m),
             scanning_sequence=list(p.scanning_sequence), sequence_variant=list(p.sequence_variant))
    return d


def evidence_fields(ev: ScanEvidence) -> dict[str, Any]:
    """The `mrlab.ScanEvidence` message's fields (nested as dicts, which the generated
    class takes as keyword arguments)."""
    out: dict[str, Any] = {"version": EVIDENCE_VERSION, "first_source": ev.series[0].sources[0],
                           "acquisition": _acquisition(ev.acquisition),
                           "snr": [_snr(r) for r in ev.snr.values()], "notes": list(ev.notes)}
    if ev.geometry is not None:
        out["geometry"] = _geometry(ev.geometry)
    if ev.repeat_geometry is not None:
        out["repeat_geometry"] = _geometry(ev.repeat_geometry)
    return out


# -- from the message ------------------------------------------------------------------

def _roi_back(m: Any) -> Roi:
    return Roi(int(m.row0_px), int(m.col0_px), int(m.height_px), int(m.width_px))


def _snr_back(m: Any) -> SnrResult:
    return SnrResult(method=m.method, snr=m.snr, snr_per_roi=tuple(m.snr_per_roi),
                     signal_per_roi=tuple(m.signal_per_roi), noise_per_roi=tuple(m.noise_per_roi),
                     rois=tuple(_roi_back(r) for r in m.rois), noise_rois=tuple(_roi_back(r) for r in m.noise_rois),
                     normalisation_factor=m.normalisation_factor)


def _geometry_back(m: Any) -> PhantomGeometry:
    return PhantomGeometry(extent_m={e.axis: e.length_m for e in m.extent}, horizontal_axis=m.horizontal_axis,
                           vertical_axis=m.vertical_axis,
                           edges_px={e.axis: (e.first_px, e.last_px) for e in m.edges},
                           hazen_length_m={e.axis: e.length_m for e in m.hazen_length},
                           centre_px=(int(m.centre_row_px), int(m.centre_col_px)) if m.has_centre else None)


def _acquisition_back(m: Any) -> Acquisition:
    return Acquisition(modality=m.modality, manufacturer=m.manufacturer, model=m.model,
                       field_strength_t=m.field_strength_t, scanning_sequence=tuple(m.scanning_sequence),
                       sequence_variant=tuple(m.sequence_variant), tr_s=m.tr_s, te_s=m.te_s, flip_rad=m.flip_rad,
                       rows=int(m.rows), cols=int(m.cols), pixel_spacing_m=(m.pixel_spacing_row_m, m.pixel_spacing_col_m),
                       slice_thickness_m=m.slice_thickness_m, bandwidth_hz_per_px=m.bandwidth_hz_per_px, nsa=m.nsa,
                       orientation=m.orientation, receive_coil=m.receive_coil, station=m.station)


def from_message(summary: Any) -> ScanEvidence | None:
    """The evidence in a decoded `mrlab.ScanSummary` message; None when the file was
    written before it was kept (version 0) or by a newer writer (another version)."""
    ev = summary.evidence
    if ev.version != EVIDENCE_VERSION:
        return None
    p = _acquisition_back(ev.acquisition)
    snr = {m.method: _snr_back(m) for m in ev.snr}
    return ScanEvidence(summary.configuration, p, (EvidenceSeries(summary.series_uid, p, (ev.first_source,)),), snr,
                        _geometry_back(ev.geometry) if ev.HasField("geometry") else None,
                        _geometry_back(ev.repeat_geometry) if ev.HasField("repeat_geometry") else None,
                        tuple(ev.notes))


def same_evidence(a: ScanEvidence, b: ScanEvidence) -> bool:
    """Field-for-field equality, NaN equal to NaN (what a round trip through the file keeps)."""
    return _same(asdict(a), asdict(b))


def _same(x: Any, y: Any) -> bool:
    if isinstance(x, float) and isinstance(y, float):
        return x == y or (math.isnan(x) and math.isnan(y))
    if isinstance(x, dict) and isinstance(y, dict):
        return list(x) == list(y) and all(_same(x[k], y[k]) for k in x)
    if isinstance(x, (list, tuple)) and isinstance(y, (list, tuple)):
        return len(x) == len(y) and all(_same(u, v) for u, v in zip(x, y))
    return bool(x == y)
