"""Per-series summary (mirrors mrlab.ScanSummary in schemas/mrlab/scanner.proto) and
foxglove.RawImage-ready fields for an image. Pure."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Mapping

import numpy as np

from mrlab.scan.checks import DEFAULT_M3_AXES, snr_change_pct
from mrlab.scan.distortion import distortion_pct
from mrlab.scan.series import ScanAnalysis


@dataclass(frozen=True)
class ScanSummary:
    """Field for field the ScanSummary proto message (SI units, pct for percentages).

    pixel_spacing_m is the in-plane spacing (the geometric mean if rows and columns differ).
    """

    series_uid: str
    configuration: str
    method: str
    snr: float
    snr_normalised: float
    snr_change_pct: float
    distortion_sagittal_pct: float
    distortion_axial_pct: float
    tr_s: float
    te_s: float
    flip_rad: float
    pixel_spacing_m: float

    def as_dict(self) -> dict[str, Any]:
        """Keyword arguments for the generated ScanSummary message class."""
        return asdict(self)


def summarise(analysis: ScanAnalysis, baseline: ScanAnalysis | None = None, method: str | None = None,
              m3_axes: Mapping[str, str] = DEFAULT_M3_AXES) -> ScanSummary:
    """The summary of one configuration; changes vs `baseline` are NaN when there is none
    (or for the baseline itself) or when an axis is not in the image plane."""
    method = method or next(m for m in ("subtraction", "smoothed_subtraction", "single_image") if m in analysis.snr)
    if method not in analysis.snr:
        raise ValueError(f"method {method!r} was not computed for {analysis.configuration}: {sorted(analysis.snr)}")
    r = analysis.snr[method]
    change = math.nan
    dist: dict[str, float] = {}
    if baseline is not None and baseline is not analysis:
        if method in baseline.snr:
            change, _ = snr_change_pct(baseline.snr[method], r)
        if baseline.geometry is not None and analysis.geometry is not None:
            try:
                dist = distortion_pct(analysis.geometry, baseline.geometry)
            except ValueError:
                dist = {}
    p = analysis.protocol
    spacing = p.pixel_spacing_m[0] if math.isclose(p.pixel_spacing_m[0], p.pixel_spacing_m[1], rel_tol=1e-6) \
        else math.sqrt(p.pixel_spacing_m[0] * p.pixel_spacing_m[1])
    return ScanSummary(
        series_uid=analysis.series[0].series_uid, configuration=analysis.configuration, method=method,
        snr=r.snr, snr_normalised=r.snr_normalised, snr_change_pct=change,
        distortion_sagittal_pct=dist.get(m3_axes["sagittal"], math.nan),
        distortion_axial_pct=dist.get(m3_axes["axial"], math.nan),
        tr_s=p.tr_s, te_s=p.te_s, flip_rad=p.flip_rad, pixel_spacing_m=spacing,
    )


def raw_image_fields(pixels: np.ndarray) -> dict[str, Any]:
    """width, height, encoding, step, data for foxglove.RawImage (little-endian rows).

    Integer images in 0..65535 become 'mono16'; anything else (negative, rescaled float)
    '32FC1'. Values are kept, not windowed.
    """
    a = np.asarray(pixels)
    if a.ndim != 2 or a.shape[0] == 0 or a.shape[1] == 0:
        raise ValueError(f"pixels must be a non-empty 2-D array, got shape {a.shape}")
    if np.issubdtype(a.dtype, np.integer) and (a.size == 0 or (a.min() >= 0 and a.max() <= 0xFFFF)):
        out, encoding = a.astype("<u2"), "mono16"
    elif np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating):
        out, encoding = a.astype("<f4"), "32FC1"
        if not np.isfinite(out).all():
            raise ValueError("pixels contain values that are not finite in float32")
    else:
        raise ValueError(f"pixels must be integer or float, got dtype {a.dtype}")
    out = np.ascontiguousarray(out)
    height, width = out.shape
    return dict(width=int(width), height=int(height), encoding=encoding,
                step=int(width * out.itemsize), data=out.tobytes())


def scan_messages(analysis: ScanAnalysis, baseline: ScanAnalysis | None = None,
                  fallback_t0_ns: int = 0, slice_step_ns: int = 1_000_000) -> list[tuple[str, int, dict[str, Any]]]:
    """(topic, log_time_ns, fields) for every image (/scanner/image, foxglove.RawImage) and
    the summary (/scanner/summary, mrlab.ScanSummary) of one configuration.

    Times are the images' acquisition times; an image without one gets fallback_t0_ns plus
    slice_step_ns per image. RawImage's `timestamp` is left to the writer: set it from
    log_time_ns. The summary is stamped with the last image's time.
    """
    out: list[tuple[str, int, dict[str, Any]]] = []
    k = 0
    t = fallback_t0_ns
    for s in analysis.series:
        for im in s.images:
            t = im.acquired_ns if im.acquired_ns is not None else fallback_t0_ns + k * slice_step_ns
            fields = raw_image_fields(im.pixels)
            fields["frame_id"] = f"scanner/{analysis.configuration}/{s.series_uid}"
            out.append(("/scanner/image", int(t), fields))
            k += 1
    out.append(("/scanner/summary", int(t), summarise(analysis, baseline).as_dict()))
    return out
