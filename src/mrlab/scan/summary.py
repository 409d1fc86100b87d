"""What a scan measured, for people and for the proto (pure).

`summarise` gives `ScanSummary`, field for field the mrlab.ScanSummary proto message on
/scanner/summary (NaN where not measured). `scan_report(analysis, baseline).as_json()`
gives everything a radiographer or QA physicist cross-checks against hazen, as plain JSON
(None where not measured; every unit in the field name; lengths in mm and percentages in
pct as hazen reports them, SNR unit 1):

    summary_version: 2
    series_uid, configuration
    pixel_values: "stored"            the values every figure below and the M checks use
    pixel_values_reason: str          why (hazen measures stored values; the intercept)
    checks_snr_method: str            the SNR method M2 compares ("subtraction" if a pair; "" if none)
    summary: {ScanSummary fields}     the proto fields, NaN as None
    images: [IMAGE]                   each analysed image (both of a pair)
    pairs: [PAIR]                     each subtraction pair
    geometry: GEOMETRY | None         the M3 measurement on the analysed image
    acr: ACR | None                   hazen's ACR tasks, when the series is an axial ACR series
    notes: [str]                      what could not be measured, and why

    IMAGE = {source, series_uid, series_number, instance_number, description, slice_index,
             orientation, centre_row_px, centre_col_px, normalisation_factor,
             rescale_slope, rescale_intercept,
             smoothed: SNR | None            stored values, hazen's smoothing (kernel_px)
             smoothed_rescaled: SNR | None   rescaled values (None when the rescale is identity)
             single_image: SNR | None        NEMA air-noise method, stored values
             notes: [str]}
    PAIR  = {signal_source, second_source, centre_row_px, centre_col_px, normalisation_factor,
             subtraction: SNR | None, subtraction_rescaled: SNR | None, notes: [str]}
    SNR   = {method ("smoothed", "subtraction", "single_image"), pixel_values ("stored",
             "rescaled"), snr, snr_normalised, normalisation_factor, kernel_px (smoothed only),
             rois: [{row0_px, col0_px, height_px, width_px, signal_mean, noise_sd, snr}]}
             signal_mean and noise_sd are in the pixel_values' units.
    GEOMETRY = {method, centre_row_px, centre_col_px, horizontal_axis, vertical_axis,
             lengths_mm: {axis: sub-pixel length}, hazen_lengths_mm: {axis: whole-pixel length},
             distortion_pct: {axis: vs baseline} | {}}
    ACR   = {slice_sources: [str] (slice 1 first), reversed_order, nominal_diameter_mm: 190,
             geometric_accuracy: {slice1: {source, centre_x_px, centre_y_px, horizontal_mm,
                 vertical_mm}, slice5: {... , diagonal_sw_mm, diagonal_se_mm},
                 distortion_mean_error_mm, distortion_max_abs_error_mm, distortion_cov_pct} | None,
             snr: {source, centre_x_px, centre_y_px, normalisation_factor, smoothed: SNR | None,
                 smoothed_rescaled: SNR | None, subtraction: SNR | None,
                 subtraction_rescaled: SNR | None, second_source} | None,
             uniformity: {source, piu_pct, min_mean, max_mean, min_x_px, min_y_px, max_x_px,
                 max_y_px, large_radius_px, small_radius_px} | None,
             ghosting: {source, psg_pct, central_mean, top_mean, bottom_mean, left_mean,
                 right_mean} | None,
             sagittal: {source, length_mm, nominal_length_mm: 148, column_px, centre_x_px,
                 centre_y_px} | None    (a sagittal localiser: hazen's S-I length; the rest None)
             notes: [str]}

`raw_image_fields` gives foxglove.RawImage-ready fields for an image.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from mrlab import topic_names
from mrlab.scan.acr.analysis import ACR_SNR_KERNEL_PX
from mrlab.scan.acr.mask import NOMINAL_DIAMETER_MM
from mrlab.scan.acr.sagittal import NOMINAL_LENGTH_MM
from mrlab.scan.checks import DEFAULT_M3_AXES, CheckedScan, snr_change_pct
from mrlab.scan.distortion import distortion_pct
from mrlab.scan.evidence import evidence_fields, evidence_of
from mrlab.scan.quality import PIXEL_VALUES_FOR_CHECKS, PIXEL_VALUES_REASON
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


def summarise(analysis: ScanAnalysis, baseline: CheckedScan | None = None, method: str | None = None,
              m3_axes: Mapping[str, str] = DEFAULT_M3_AXES) -> ScanSummary:
    """The summary of one configuration; changes vs `baseline` are NaN when there is none
    (or for the baseline itself) or when an axis is not in the image plane."""
    if method is None:
        method = next((m for m in ("subtraction", "smoothed_subtraction", "single_image") if m in analysis.snr), "")
    if method and method not in analysis.snr:
        raise ValueError(f"method {method!r} was not computed for {analysis.configuration}: {sorted(analysis.snr)}")
    r = analysis.snr.get(method)
    change = math.nan
    dist: dict[str, float] = {}
    if baseline is not None and baseline is not analysis:
        if r is not None and method in baseline.snr:
            change, _ = snr_change_pct(baseline.snr[method], r)
        if baseline.geometry is not None and analysis.geometry is not None:
            try:
                dist = distortion_pct(analysis.geometry, baseline.geometry)
            except ValueError:
                dist = {}
    p = analysis.acquisition
    spacing = p.pixel_spacing_m[0] if math.isclose(p.pixel_spacing_m[0], p.pixel_spacing_m[1], rel_tol=1e-6) \
        else math.sqrt(p.pixel_spacing_m[0] * p.pixel_spacing_m[1])
    return ScanSummary(
        series_uid=analysis.series[0].series_uid, configuration=analysis.configuration, method=method,
        snr=r.snr if r else math.nan, snr_normalised=r.snr_normalised if r else math.nan, snr_change_pct=change,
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


def scan_messages(analysis: ScanAnalysis, baseline: CheckedScan | None = None,
                  fallback_t0_ns: int = 0, slice_step_ns: int = 1_000_000) -> list[tuple[str, int, dict[str, Any]]]:
    """(topic, log_time_ns, fields) for every image (/scanner/image, foxglove.RawImage) and
    the summary (/scanner/summary, mrlab.ScanSummary) of one configuration.

    Times are the images' acquisition times; an image without one gets fallback_t0_ns plus
    slice_step_ns per image. RawImage's `timestamp` is left to the writer: set it from
    log_time_ns. The summary is stamped with the last image's time and carries the
    evidence the M checks read (`scan.evidence`), so a validation need not parse the upload.
    """
    out: list[tuple[str, int, dict[str, Any]]] = []
    k = 0
    t = fallback_t0_ns
    for s in analysis.series:
        for im in s.images:
            t = im.acquired_ns if im.acquired_ns is not None else fallback_t0_ns + k * slice_step_ns
            fields = raw_image_fields(im.pixels)
            fields["frame_id"] = f"scanner/{analysis.configuration}/{s.series_uid}"
            out.append((topic_names.SCANNER_IMAGE, int(t), fields))
            k += 1
    summary = summarise(analysis, baseline).as_dict() | {"evidence": evidence_fields(evidence_of(analysis))}
    out.append((topic_names.SCANNER_SUMMARY, int(t), summary))
    return out


SUMMARY_VERSION = 2
_METHOD_NAMES = {"smoothed_subtraction": "smoothed", "subtraction": "subtraction", "single_image": "single_image"}


@dataclass(frozen=True)
class ScanReport:
    """The JSON-able report of one configuration (see the module docstring for its shape)."""

    data: dict[str, Any]

    def as_json(self) -> dict[str, Any]:
        return self.data


def _num(v: Any) -> Any:
    """NaN/inf -> None, numpy scalars -> Python numbers (JSON has no NaN)."""
    if v is None:
        return None
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    f = float(v)
    return f if math.isfinite(f) else None


def _clean(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, str) or obj is None:
        return obj
    return _num(obj)


def snr_json(r: Any, pixel_values: str, kernel_px: int | None = None) -> dict[str, Any] | None:
    """One SnrResult as the report's SNR object."""
    if r is None:
        return None
    rois = [dict(row0_px=roi.row0, col0_px=roi.col0, height_px=roi.height, width_px=roi.width,
                 signal_mean=sig, noise_sd=noise, snr=per)
            for roi, sig, noise, per in zip(r.rois, r.signal_per_roi, r.noise_per_roi, r.snr_per_roi)]
    return dict(method=_METHOD_NAMES.get(r.method, r.method), pixel_values=pixel_values, snr=r.snr,
                snr_normalised=r.snr_normalised, normalisation_factor=r.normalisation_factor,
                kernel_px=kernel_px if r.method == "smoothed_subtraction" else None, rois=rois)


def _image_json(q: Any) -> dict[str, Any]:
    row, col = q.centre_px if q.centre_px is not None else (None, None)
    return dict(source=q.source, series_uid=q.series_uid, series_number=q.series_number,
                instance_number=q.instance_number, description=q.description, slice_index=q.slice_index,
                orientation=q.orientation, centre_row_px=row, centre_col_px=col,
                normalisation_factor=q.normalisation_factor, rescale_slope=q.rescale_slope,
                rescale_intercept=q.rescale_intercept,
                smoothed=snr_json(q.smoothed, "stored", q.kernel_px),
                smoothed_rescaled=snr_json(q.smoothed_rescaled, "rescaled", q.kernel_px),
                single_image=snr_json(q.single_image, "stored"), notes=list(q.notes))


def _pair_json(p: Any) -> dict[str, Any]:
    row, col = p.centre_px if p.centre_px is not None else (None, None)
    return dict(signal_source=p.signal_source, second_source=p.second_source, centre_row_px=row,
                centre_col_px=col, normalisation_factor=p.normalisation_factor,
                subtraction=snr_json(p.subtraction, "stored"),
                subtraction_rescaled=snr_json(p.subtraction_rescaled, "rescaled"), notes=list(p.notes))


def _geometry_json(g: Any, dist: Mapping[str, float]) -> dict[str, Any] | None:
    if g is None:
        return None
    row, col = g.centre_px if g.centre_px is not None else (None, None)
    return dict(method="hazen ACR lengths through the phantom centre; sub-pixel half-level edges on the same lines",
                centre_row_px=row, centre_col_px=col, horizontal_axis=g.horizontal_axis,
                vertical_axis=g.vertical_axis, lengths_mm={a: v * 1e3 for a, v in g.extent_m.items()},
                hazen_lengths_mm={a: v * 1e3 for a, v in g.hazen_length_m.items()}, distortion_pct=dict(dist))


def acr_json(acr: Any) -> dict[str, Any] | None:
    """An AcrAnalysis as the report's ACR object."""
    if acr is None:
        return None

    geo = None
    if acr.geometry is not None:
        g = acr.geometry
        geo = dict(
            slice1=dict(source=g.slice1_source, centre_x_px=g.slice1_centre_xy_px[0],
                        centre_y_px=g.slice1_centre_xy_px[1], horizontal_mm=g.slice1.horizontal_m * 1e3,
                        vertical_mm=g.slice1.vertical_m * 1e3),
            slice5=dict(source=g.slice5_source, centre_x_px=g.slice5_centre_xy_px[0],
                        centre_y_px=g.slice5_centre_xy_px[1], horizontal_mm=g.slice5.horizontal_m * 1e3,
                        vertical_mm=g.slice5.vertical_m * 1e3, diagonal_sw_mm=g.slice5.diagonal_sw_m * 1e3,
                        diagonal_se_mm=g.slice5.diagonal_se_m * 1e3),
            distortion_mean_error_mm=g.distortion.mean_error_m * 1e3,
            distortion_max_abs_error_mm=g.distortion.max_abs_error_m * 1e3,
            distortion_cov_pct=g.distortion.cov_pct)
    snr = None
    if acr.snr is not None:
        a = acr.snr
        pair = a.pair
        snr = dict(source=a.source, centre_x_px=a.centre_xy_px[0], centre_y_px=a.centre_xy_px[1],
                   normalisation_factor=a.normalisation_factor,
                   smoothed=snr_json(a.smoothed, "stored", ACR_SNR_KERNEL_PX),
                   smoothed_rescaled=snr_json(a.smoothed_rescaled, "rescaled", ACR_SNR_KERNEL_PX),
                   subtraction=snr_json(pair.subtraction, "stored") if pair else None,
                   subtraction_rescaled=snr_json(pair.subtraction_rescaled, "rescaled") if pair else None,
                   second_source=pair.second_source if pair else None)
    uni = None
    if acr.uniformity is not None:
        u = acr.uniformity
        uni = dict(source=acr.uniformity_source, piu_pct=u.piu_pct, min_mean=u.min_mean, max_mean=u.max_mean,
                   min_x_px=u.min_xy_px[0], min_y_px=u.min_xy_px[1], max_x_px=u.max_xy_px[0],
                   max_y_px=u.max_xy_px[1], large_radius_px=u.large_radius_px, small_radius_px=u.small_radius_px)
    gh = None
    if acr.ghosting is not None:
        h = acr.ghosting
        gh = dict(source=acr.uniformity_source, psg_pct=h.psg_pct, central_mean=h.central_mean,
                  top_mean=h.top_mean, bottom_mean=h.bottom_mean, left_mean=h.left_mean, right_mean=h.right_mean)
    sag = None
    if acr.sagittal is not None:
        g = acr.sagittal
        sag = dict(source=acr.sources[0], length_mm=g.length_m * 1e3, nominal_length_mm=NOMINAL_LENGTH_MM,
                   column_px=g.column_px, centre_x_px=g.centre_xy_px[0], centre_y_px=g.centre_xy_px[1])
    return dict(slice_sources=list(acr.sources), reversed_order=acr.reversed_order,
                nominal_diameter_mm=NOMINAL_DIAMETER_MM, geometric_accuracy=geo, snr=snr, uniformity=uni,
                ghosting=gh, sagittal=sag, notes=list(acr.notes))


def scan_report(analysis: ScanAnalysis, baseline: CheckedScan | None = None,
                m3_axes: Mapping[str, str] = DEFAULT_M3_AXES) -> ScanReport:
    """The full JSON-able report of one configuration (module docstring: its fields)."""
    summary = summarise(analysis, baseline, m3_axes=m3_axes)
    dist: dict[str, float] = {}
    if baseline is not None and baseline is not analysis and baseline.geometry is not None \
            and analysis.geometry is not None:
        try:
            dist = distortion_pct(analysis.geometry, baseline.geometry)
        except ValueError:
            dist = {}
    data = dict(summary_version=SUMMARY_VERSION, series_uid=summary.series_uid,
                configuration=analysis.configuration, pixel_values=PIXEL_VALUES_FOR_CHECKS,
                pixel_values_reason=PIXEL_VALUES_REASON, checks_snr_method=summary.method,
                summary=summary.as_dict(), images=[_image_json(q) for q in analysis.images],
                pairs=[_pair_json(p) for p in analysis.pairs], geometry=_geometry_json(analysis.geometry, dist),
                acr=acr_json(getattr(analysis, "acr", None)), notes=list(analysis.notes))
    return ScanReport(_clean(data))
