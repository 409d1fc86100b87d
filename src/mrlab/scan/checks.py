"""Image-quality checks (M1 protocol, M2 SNR change, M3 distortion) as Verdict-shaped dicts.

Pure. Thresholds are parameters (the spec files own the numbers); each result carries
check_id, spec_ids, status (pass|fail|inconclusive|not_applicable), value, threshold, unit, margin
(threshold - |value|, > 0 passes), window_start_s/window_end_s, reason, spec_version and
details, so `mrlab.validate.verdict.Verdict(**d)` takes it as is. Numbers not measured
are NaN (a scan has no time window: NaN), never None.
A check says "inconclusive" when it cannot decide, e.g. when the measurement's own
uncertainty (k x standard error from the ROI spread) is larger than the limit, and
"not_applicable" when the scan was taken with another protocol than the paper's (M1):
its figures cannot be compared with the paper's limits, which is no failure.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from mrlab.scan.acquisition import Acquisition, AcquisitionSpec, acquisition_conformance
from mrlab.scan.distortion import PhantomGeometry, distortion_pct
from mrlab.scan.series import CONFIGURATIONS, SeriesView, ensure_same_acquisition
from mrlab.scan.snr import SnrResult

# M3 quotes (sagittal, axial): the anatomical sagittal axis is antero-posterior and the
# axial (longitudinal, along the bore) axis is superior-inferior. Overridable.
DEFAULT_M3_AXES: Mapping[str, str] = {"sagittal": "AP", "axial": "SI"}


class CheckedSeries(SeriesView, Protocol):
    """The analysed series as the checks read it."""

    @property
    def series_uid(self) -> str: ...


@runtime_checkable
class CheckedScan(Protocol):
    """What the checks read of one configuration's analysis: a `ScanAnalysis`, or the
    `scan.evidence.ScanEvidence` a validation rebuilds from the run file (isinstance
    checks that the members are there: how a check tells it from other attachments)."""

    @property
    def configuration(self) -> str: ...

    @property
    def acquisition(self) -> Acquisition: ...

    @property
    def series(self) -> Sequence[CheckedSeries]: ...

    @property
    def snr(self) -> Mapping[str, SnrResult]: ...

    @property
    def geometry(self) -> PhantomGeometry | None: ...

    @property
    def notes(self) -> Sequence[str]: ...

    def repeatability_pct(self) -> dict[str, float]: ...


@dataclass(frozen=True)
class ImageQualityThresholds:
    """Limits per robot configuration: |SNR change| (M2, %) and |distortion| per axis (M3, %)."""

    snr_change_pct_max: Mapping[str, float]
    distortion_pct_max: Mapping[str, Mapping[str, float]]
    m3_axes: Mapping[str, str] = field(default_factory=lambda: dict(DEFAULT_M3_AXES))
    snr_method: str = "subtraction"
    coverage_k: float = 2.0
    require_resolvable: bool = True
    snr_spec_id: str = "M2"
    distortion_spec_id: str = "M3"
    spec_version: str = ""

    def __post_init__(self) -> None:
        for cfg, lim in self.snr_change_pct_max.items():
            _check_cfg(cfg, "snr_change_pct_max")
            if not (lim >= 0 and math.isfinite(lim)):
                raise ValueError(f"snr_change_pct_max[{cfg!r}] must be finite and >= 0, got {lim!r}")
        for cfg, per_axis in self.distortion_pct_max.items():
            _check_cfg(cfg, "distortion_pct_max")
            for ax, lim in per_axis.items():
                if ax not in self.m3_axes:
                    raise ValueError(f"distortion_pct_max[{cfg!r}] axis {ax!r} is not in m3_axes {sorted(self.m3_axes)}")
                if not (lim >= 0 and math.isfinite(lim)):
                    raise ValueError(f"distortion_pct_max[{cfg!r}][{ax!r}] must be finite and >= 0, got {lim!r}")
        if not self.coverage_k > 0:
            raise ValueError(f"coverage_k must be > 0, got {self.coverage_k}")


def _check_cfg(cfg: str, name: str) -> None:
    if cfg not in CONFIGURATIONS or cfg == "baseline":
        raise ValueError(f"{name}: configuration {cfg!r} must be one of {CONFIGURATIONS[1:]}")


def snr_change_pct(baseline: SnrResult, robot: SnrResult) -> tuple[float, float]:
    """(change %, its standard error %) of robot SNR vs baseline.

    The error is the larger of (a) the spread of per-ROI ratios when both have the same ROI
    count (pairing cancels the coil's spatial sensitivity) and (b) the sampling error of
    two independent acquisitions' noise estimates (`SnrResult.sampling_se`). Two scans are
    independent acquisitions, so (b) applies even when the numbers happen to agree.
    """
    if not baseline.snr > 0:
        raise ValueError(f"baseline SNR must be > 0, got {baseline.snr}")
    change = 100.0 * (robot.snr - baseline.snr) / baseline.snr
    b, r = np.asarray(baseline.snr_per_roi), np.asarray(robot.snr_per_roi)
    candidates = []
    if b.size == r.size and b.size > 1:
        ratios = 100.0 * (r / b - 1.0)
        candidates.append(float(ratios.std(ddof=1) / math.sqrt(ratios.size)))
    sampling = 100.0 * math.hypot(baseline.sampling_se / baseline.snr, robot.sampling_se / robot.snr) \
        * (robot.snr / baseline.snr)
    candidates.append(sampling)
    finite = [c for c in candidates if math.isfinite(c)]
    return change, (max(finite) if finite else math.nan)


def _verdict(check_id: str, spec_ids: list[str], status: str, value: float | None, threshold: float | None,
             unit: str, reason: str, spec_version: str, details: dict[str, Any]) -> dict[str, Any]:
    value = math.nan if value is None else float(value)
    threshold = math.nan if threshold is None else float(threshold)
    margin = threshold - abs(value)  # NaN when either is unknown
    return dict(check_id=check_id, spec_ids=list(spec_ids), status=status, value=value, threshold=threshold,
                unit=unit, margin=margin, window_start_s=math.nan, window_end_s=math.nan, reason=reason,
                spec_version=spec_version, details=details)


def _decide(value: float, se: float, limit: float, k: float, require_resolvable: bool) -> tuple[str, str]:
    """pass/fail on |value| <= limit; inconclusive when |value| +- k*se contains the limit."""
    u = k * se if math.isfinite(se) else math.nan
    if require_resolvable and math.isfinite(u) and abs(abs(value) - limit) < u:
        return "inconclusive", (f"|{value:.3g}| vs limit {limit:.3g} is within the measurement "
                                f"uncertainty +-{u:.3g} (k={k:g}): the data cannot decide")
    if abs(value) <= limit:
        return "pass", f"|{value:.3g}| <= {limit:.3g}"
    return "fail", f"|{value:.3g}| > {limit:.3g}"


def scan_checks(baseline: CheckedScan, robot: CheckedScan, thresholds: ImageQualityThresholds) -> list[dict[str, Any]]:
    """M2 (SNR change) and M3 (distortion per axis) of one robot configuration vs baseline.

    Raises BadUpload when the two scans' protocols differ (the comparison would be void).
    """
    if baseline.configuration != "baseline":
        raise ValueError(f"baseline must be the 'baseline' configuration, got {baseline.configuration!r}")
    cfg = robot.configuration
    if cfg == "baseline":
        raise ValueError("robot must be a robot configuration (bedside, in_bore, actuating), got 'baseline'")
    ensure_same_acquisition(baseline.series[0], robot.series[0], f"baseline and {cfg}")
    t = thresholds
    out: list[dict[str, Any]] = []
    # M2 -------------------------------------------------------------------------------
    check_id = f"scan.snr_change.{cfg}"
    limit = t.snr_change_pct_max.get(cfg)
    method = t.snr_method
    if method not in baseline.snr or method not in robot.snr:
        missing = "baseline" if method not in baseline.snr else cfg
        said = [n for n in (baseline if missing == "baseline" else robot).notes if method in n]
        out.append(_verdict(check_id, [t.snr_spec_id], "inconclusive", None, limit, "pct",
                            f"{method} SNR is not available for {missing}" + (f": {said[0]}" if said else ""),
                            t.spec_version, {"configuration": cfg, "method": method}))
    else:
        b, r = baseline.snr[method], robot.snr[method]
        change, se = snr_change_pct(b, r)
        details = {"configuration": cfg, "method": method, "snr_baseline": b.snr, "snr_robot": r.snr,
                   "standard_error_pct": se, "coverage_k": t.coverage_k}
        if limit is None:
            out.append(_verdict(check_id, [t.snr_spec_id], "inconclusive", change, None, "pct",
                                f"no {t.snr_spec_id} limit given for configuration {cfg!r}", t.spec_version, details))
        else:
            status, why = _decide(change, se, limit, t.coverage_k, t.require_resolvable)
            out.append(_verdict(check_id, [t.snr_spec_id], status, change, limit, "pct",
                                f"SNR change {cfg} vs baseline ({method}): {why}", t.spec_version, details))
    # M3 -------------------------------------------------------------------------------
    limits = t.distortion_pct_max.get(cfg, {})
    dist: dict[str, float] = {}
    geometry_note = ""
    if baseline.geometry is None or robot.geometry is None:
        geometry_note = "phantom geometry not measured for " + ("baseline" if baseline.geometry is None else cfg)
    else:
        try:
            dist = distortion_pct(robot.geometry, baseline.geometry)
        except ValueError as exc:
            geometry_note = str(exc)
    for name, patient_axis in t.m3_axes.items():
        check_id = f"scan.distortion_{name}.{cfg}"
        limit = limits.get(name)
        rep_b, rep_r = baseline.repeatability_pct(), robot.repeatability_pct()
        details = {"configuration": cfg, "axis": name, "patient_axis": patient_axis,
                   "distortion_pct_by_axis": dist,
                   # |difference| between each configuration's two repeats: the scale of
                   # measurement noise on this axis (one sample each, so indicative only)
                   "repeatability_pct": {"baseline": rep_b.get(patient_axis, math.nan),
                                         cfg: rep_r.get(patient_axis, math.nan)}}
        if patient_axis not in dist:
            reason = geometry_note  # set when either scan's geometry is missing
            if not reason and robot.geometry is not None:
                reason = (f"the {patient_axis} axis ({name}) is not in the image plane "
                          f"({robot.acquisition.orientation} images show {'/'.join(robot.geometry.extent_m)})")
            out.append(_verdict(check_id, [t.distortion_spec_id], "inconclusive", None, limit, "pct",
                                reason, t.spec_version, details))
            continue
        value = dist[patient_axis]
        if limit is None:
            out.append(_verdict(check_id, [t.distortion_spec_id], "inconclusive", value, None, "pct",
                                f"no {t.distortion_spec_id} {name} limit given for {cfg!r}", t.spec_version, details))
            continue
        status = "pass" if abs(value) <= limit else "fail"
        out.append(_verdict(check_id, [t.distortion_spec_id], status, value, limit, "pct",
                            f"{name} ({patient_axis}) distortion {cfg} vs baseline: |{value:.3g}| "
                            f"{'<=' if status == 'pass' else '>'} {limit:.3g} %", t.spec_version, details))
    return out


def acquisition_checks(analysis: CheckedScan, spec: AcquisitionSpec) -> list[dict[str, Any]]:
    """M1: one Verdict-shaped dict per protocol field of the analysed series.

    A field that differs from the paper's protocol is not_applicable (the scan was
    taken with another protocol: a choice, not a fault), naming the values; a field the
    header lacks stays inconclusive."""
    out = []
    for row in acquisition_conformance(analysis.acquisition, spec):
        numeric = isinstance(row["required"], (int, float))
        status, reason = row["status"], row["reason"]
        if status == "fail":
            status = "not_applicable"
            reason = (f"{reason}: the scan was taken with another protocol than {spec.spec_id} (the paper's), "
                      f"so the paper's figures do not apply to it")
        out.append(_verdict(
            f"scan.protocol.{row['field']}.{analysis.configuration}", [spec.spec_id], status,
            row["value"] if numeric else None, row["required"] if numeric else None, row["unit"] or "1",
            reason, spec.spec_version,
            {"configuration": analysis.configuration, "tolerance": row["tolerance"],
             "series_uid": analysis.series[0].series_uid,
             **({} if numeric else {"measured": row["value"], "required": row["required"]})},
        ))
        if numeric and row.get("margin") is not None:
            out[-1]["margin"] = row["margin"]  # tolerance - |deviation from the required value|
    return out


def protocol_mismatch(m1: list[dict[str, Any]]) -> str:
    """Why the paper's limits do not apply (the M1 fields that differ), '' when they do."""
    off = [d["check_id"].split(".")[2] for d in m1 if d["status"] == "not_applicable"]
    return "" if not off else f"protocol differs from M1 in {', '.join(off)}"


def not_applicable(verdicts: list[dict[str, Any]], why: str) -> list[dict[str, Any]]:
    """M2/M3 verdicts of a scan not taken with the paper's protocol: each decided one
    (pass or fail) becomes not_applicable, keeping its value and, in details, what it
    would have been against the paper's limit. Undecided ones stay inconclusive."""
    out = []
    for d in verdicts:
        if d["status"] in ("pass", "fail"):
            d = dict(d, status="not_applicable", details=dict(d["details"], against_paper_limit=d["status"]),
                     reason=f"{why}: the paper's limit does not apply (measured: {d['reason']})")
        out.append(d)
    return out
