"""MR scan frames for replay: foxglove.RawImage pixels, their SNR ROIs and the series
summaries. Decoding and ROI placement are pure; `read_scans(mcap_path)` is the file edge."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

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
    from mrlab.scan.snr import auto_rois

    reasons = []
    for shape in ("circle", "rectangle"):
        try:
            _, rois = auto_rois(np.asarray(pixels, dtype=np.float64), shape)
        except ValueError as exc:
            reasons.append(f"{shape}: {exc}")
            continue
        return [(r.row0, r.col0, r.height, r.width) for r in rois], ""
    return [], "no SNR ROIs: " + "; ".join(reasons)


def read_scans(mcap_path: Path, t0_ns: int = 0) -> tuple[list[ScanFrame], list[ScanSummaryRow]]:
    """Images and summaries of a scan run's MCAP (empty lists when it has none)."""
    from google.protobuf.json_format import MessageToDict

    from mrlab.schemas import registry
    from mrlab.store.mcap.reader import read_raw_messages, read_summary

    topics = set(read_summary(mcap_path).topics)
    reg = registry()
    frames: list[ScanFrame] = []
    rows: list[ScanSummaryRow] = []
    if "/scanner/image" in topics:
        cls = reg.message_class("foxglove.RawImage")
        for i, (t_ns, data) in enumerate(read_raw_messages(mcap_path, "/scanner/image")):
            m = cls.FromString(data)
            px = decode_raw_image(m.width, m.height, m.encoding, m.step, m.data)
            rois, note = snr_rois(px)
            frames.append(ScanFrame((t_ns - t0_ns) / 1e9, m.frame_id or f"image{i}", px, rois, note))
    if "/scanner/summary" in topics:
        cls = reg.message_class("mrlab.ScanSummary")
        for t_ns, data in read_raw_messages(mcap_path, "/scanner/summary"):
            d = MessageToDict(cls.FromString(data), preserving_proto_field_name=True, always_print_fields_with_no_presence=True)
            rows.append(ScanSummaryRow((t_ns - t0_ns) / 1e9, d))
    return frames, rows


def as_float(v) -> float:
    """A MessageToDict number ('NaN', 'Infinity' come as strings) as float; NaN if not one."""
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan
