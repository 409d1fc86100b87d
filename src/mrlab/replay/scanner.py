"""MR scan frames for replay: foxglove.RawImage pixels, their SNR ROIs and the series
summaries, and the scan's results record (run metadata `scan_summary`) as a document.
Decoding, ROI placement and the document are pure; `read_scans`/`read_scan_record` are
the file edge. The ROIs drawn are the analysis's own (from the record) where it measured
that image, else hazen's layout placed here."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from google.protobuf.json_format import MessageToDict

from mrlab import topic_names
from mrlab.scan.snr import auto_rois
from mrlab.schemas import registry
from mrlab.store.mcap.reader import read_raw_messages, read_summary

_DTYPES = {"mono16": "<u2", "mono8": "u1", "32FC1": "<f4", "16UC1": "<u2", "8UC1": "u1"}


@dataclass
class ScanFrame:
    """One MR image at run time `t_s`, with the ROIs (row0, col0, height, width) the SNR
    is measured in (hazen layout, `mrlab.scan`), or none and the reason why."""

    t_s: float
    label: str
    pixels: np.ndarray
    rois: list[tuple[int, int, int, int]] = field(default_factory=list)
    roi_note: str = ""
    roi_labels: list[str] = field(default_factory=list)  # per ROI: what was measured in it


@dataclass
class ScanSummaryRow:
    """A /scanner/summary message at run time `t_s` (field names of ScanSummary)."""

    t_s: float
    fields: dict


def decode_raw_image(width: int, height: int, encoding: str, step: int, data: bytes) -> np.ndarray:
    """foxglove.RawImage fields -> (height, width) array; ValueError naming the field."""
    if encoding not in _DTYPES:
        raise ValueError(f"encoding {encoding!r} is not one of {', '.join(_DTYPES)}")
    dt = np.dtype(_DTYPES[encoding])
    if width <= 0 or height <= 0:
        raise ValueError(f"width and height must be > 0, got {width} x {height}")
    if step < width * dt.itemsize:
        raise ValueError(f"step {step} is shorter than a row of {width} x {dt.itemsize} bytes")
    if len(data) < step * height:
        raise ValueError(f"data has {len(data)} bytes, {step} x {height} needed")
    rows = np.frombuffer(data, dtype=np.uint8, count=step * height).reshape(height, step)
    return rows[:, : width * dt.itemsize].copy().view(dt).reshape(height, width)


def snr_rois(pixels: np.ndarray) -> tuple[list[tuple[int, int, int, int]], str]:
    """hazen's five SNR ROIs on the phantom found in `pixels` (circle first, then
    rectangle), or no ROIs and why (no phantom, phantom at the edge)."""
    reasons = []
    for shape in ("circle", "rectangle"):
        try:
            _, rois = auto_rois(np.asarray(pixels, dtype=np.float64), shape)
        except ValueError as exc:
            reasons.append(f"{shape}: {exc}")
            continue
        return [(r.row0, r.col0, r.height, r.width) for r in rois], ""
    return [], "no SNR ROIs: " + "; ".join(reasons)


def read_scan_record(mcap_path: Path) -> dict | None:
    """The results record a scan run's MCAP carries (`mrlab.run` metadata `scan_summary`)."""

    raw = read_summary(mcap_path).metadata_dict.get("scan_summary")
    if not raw:
        return None
    try:
        rec = json.loads(raw)
    except ValueError:
        return None
    return rec if isinstance(rec, dict) else None


def record_rois(record: dict | None) -> dict[tuple[str, int], list[tuple[list, list[str]]]]:
    """(series_uid, slice_index) -> [(ROIs, labels)] in the record's image order: the
    smoothed-SNR ROIs (else single-image) each analysed image was measured in."""
    out: dict[tuple[str, int], list[tuple[list, list[str]]]] = {}
    for im in (record or {}).get("images") or []:
        r = im.get("smoothed") or im.get("single_image") or {}
        boxes, labels = [], []
        for i, x in enumerate(r.get("rois") or []):
            try:
                boxes.append((int(x["row0_px"]), int(x["col0_px"]), int(x["height_px"]), int(x["width_px"])))
            except (KeyError, TypeError, ValueError):
                continue
            labels.append(f"ROI {i + 1}: mean {_g(x.get('signal_mean'))}, SD {_g(x.get('noise_sd'))}")
        if boxes and im.get("series_uid") is not None and im.get("slice_index") is not None:
            out.setdefault((str(im["series_uid"]), int(im["slice_index"])), []).append((boxes, labels))
    return out


def _g(v, digits: int = 5) -> str:
    f = as_float(v)
    return "-" if not math.isfinite(f) else f"{f:.{digits}g}"


def read_scans(mcap_path: Path, t0_ns: int = 0) -> tuple[list[ScanFrame], list[ScanSummaryRow]]:
    """Images and summaries of a scan run's MCAP (empty lists when it has none)."""

    topics = set(read_summary(mcap_path).topics)
    reg = registry()
    frames: list[ScanFrame] = []
    rows: list[ScanSummaryRow] = []
    if topic_names.SCANNER_IMAGE in topics:
        cls = reg.message_class("foxglove.RawImage")
        measured = record_rois(read_scan_record(mcap_path))
        seen: dict[str, int] = {}
        for i, (t_ns, data) in enumerate(read_raw_messages(mcap_path, topic_names.SCANNER_IMAGE)):
            m = cls.FromString(data)
            px = decode_raw_image(m.width, m.height, m.encoding, m.step, m.data)
            uid = (m.frame_id or "").rsplit("/", 1)[-1]
            k = seen[uid] = seen.get(uid, -1) + 1  # the frame's index in its series (scan_messages' order)
            hit = measured.get((uid, k))
            if hit:
                (rois, labels), rest = hit[0], hit[1:]
                measured[(uid, k)] = rest
                frames.append(ScanFrame((t_ns - t0_ns) / 1e9, m.frame_id or f"image{i}", px, rois, "", labels))
                continue
            rois, note = snr_rois(px)
            frames.append(ScanFrame((t_ns - t0_ns) / 1e9, m.frame_id or f"image{i}", px, rois, note))
    if topic_names.SCANNER_SUMMARY in topics:
        cls = reg.message_class("mrlab.ScanSummary")
        for t_ns, data in read_raw_messages(mcap_path, topic_names.SCANNER_SUMMARY):
            d = MessageToDict(cls.FromString(data), preserving_proto_field_name=True, always_print_fields_with_no_presence=True)
            rows.append(ScanSummaryRow((t_ns - t0_ns) / 1e9, d))
    return frames, rows


def as_float(v) -> float:
    """A MessageToDict number ('NaN', 'Infinity' come as strings) as float; NaN if not one."""
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def results_markdown(record: dict) -> str:
    """The record as the dashboard's document: scanner and coil, one SNR table (each
    image's and pair's SNR by method, raw and normalised, factor, centre), geometry, ACR
    figures, notes and warnings."""
    md = [f"### {record.get('scanner', 'scanner ?')}, coil {record.get('coil') or '-'}",
          f"configuration **{record.get('configuration', '?')}**; pixel values **{record.get('pixel_values', '?')}**"
          f" (M checks use the {record.get('checks_snr_method', '?')} SNR)", "",
          "| image / pair | method | values | SNR | SNR normalised | factor | centre (row, col) px |",
          "|---|---|---|---|---|---|---|"]

    def row(where: str, r, centre) -> None:
        if isinstance(r, dict) and r.get("snr") is not None:
            md.append(f"| {where} | {r.get('method', '?')} | {r.get('pixel_values', '?')} | {_g(r.get('snr'))} | "
                      f"{_g(r.get('snr_normalised'))} | {_g(r.get('normalisation_factor'))} | "
                      f"{_g(centre[0])}, {_g(centre[1])} |")

    for im in record.get("images") or []:
        for key in ("smoothed", "smoothed_rescaled", "single_image"):
            row(str(im.get("source", "?")), im.get(key), (im.get("centre_row_px"), im.get("centre_col_px")))
    for p in record.get("pairs") or []:
        for key in ("subtraction", "subtraction_rescaled"):
            row(f"{p.get('signal_source', '?')} - {p.get('second_source', '?')}", p.get(key),
                (p.get("centre_row_px"), p.get("centre_col_px")))
    geo = record.get("geometry")
    if isinstance(geo, dict):
        lengths = ", ".join(f"{a} {_g(v)} mm" for a, v in (geo.get("lengths_mm") or {}).items())
        dist = ", ".join(f"{a} {_g(v)} %" for a, v in (geo.get("distortion_pct") or {}).items())
        md += ["", f"**Geometry**: {lengths or '-'}" + (f"; distortion vs baseline {dist}" if dist else "")]
    acr = record.get("acr")
    if isinstance(acr, dict):
        ga = acr.get("geometric_accuracy") or {}
        s1, s5 = ga.get("slice1") or {}, ga.get("slice5") or {}
        md += ["", "**ACR**: "
               + f"slice 1 {_g(s1.get('horizontal_mm'))} x {_g(s1.get('vertical_mm'))} mm; "
               + f"slice 5 {_g(s5.get('horizontal_mm'))} x {_g(s5.get('vertical_mm'))} mm, diagonals "
               + f"{_g(s5.get('diagonal_sw_mm'))} / {_g(s5.get('diagonal_se_mm'))} mm; "
               + f"uniformity (PIU) {_g((acr.get('uniformity') or {}).get('piu_pct'))} %; "
               + f"ghosting (PSG) {_g((acr.get('ghosting') or {}).get('psg_pct'), 3)} %; "
               + f"SNR {_g(((acr.get('snr') or {}).get('smoothed') or {}).get('snr'))}"]
    for title, key in (("Warnings", "warnings"), ("Notes", "notes")):
        items = record.get(key) or []
        if items:
            md += ["", f"**{title}**", *(f"- {x}" for x in items)]
    return "\n".join(md)
