"""MR image quality from DICOM: SNR (NEMA MS 1, hazen-compatible), distortion, M1-M3 checks.

Pure cores (`phantom`, `snr`, `quality`, `distortion`, `acquisition`, `series`, `checks`,
`summary`, and `acr/` for hazen's ACR tasks) work on numpy arrays and dataclasses; `dicom`
is the only module that reads files. `hazen_centre` calls OpenCV the way hazen does.
Pixels are the stored values, as hazen measures them; `ScanImage.rescaled_pixels` gives
the rescaled ones, whose SNR is reported beside (`quality`).

Typical use from ingest (one upload per robot configuration)::

    series = group_series(load_dicom(upload_path, name=original_filename))
    analysis = analyse_scan(series, "in_bore")           # SNR x3 methods + geometry
    verdicts = scan_checks(baseline_analysis, analysis, thresholds)   # M2, M3
    verdicts += acquisition_checks(analysis, m1_spec)                    # M1
    summary = summarise(analysis, baseline_analysis)      # -> mrlab.ScanSummary
    report = scan_report(analysis, baseline_analysis).as_json()  # every figure, plain JSON
    image = raw_image_fields(series[0].images[0].pixels)  # -> foxglove.RawImage
"""

from mrlab.scan.acquisition import Acquisition, AcquisitionSpec, acquisition_conformance, acquisition_differences
from mrlab.scan.checks import ImageQualityThresholds, acquisition_checks, scan_checks, snr_change_pct
from mrlab.scan.dicom import load_dicom
from mrlab.scan.distortion import PhantomGeometry, distortion_pct, measure_geometry
from mrlab.scan.phantom import Phantom, Roi, find_phantom, hazen_rois
from mrlab.scan.series import (
                               CONFIGURATIONS,
                               ScanAnalysis,
                               ScanImage,
                               ScanSeries,
                               analyse_scan,
                               ensure_same_acquisition,
                               group_series,
                               subtraction_pair,
)
from mrlab.scan.snr import (
                               SnrResult,
                               StackSnr,
                               auto_rois,
                               normalisation_factor,
                               snr_single_image,
                               snr_smoothed,
                               snr_stack,
                               snr_subtraction,
)
from mrlab.scan.summary import ScanReport, ScanSummary, raw_image_fields, scan_messages, scan_report, summarise

__all__ = [
    "CONFIGURATIONS", "ImageQualityThresholds", "ScanReport", "scan_report", "Phantom", "PhantomGeometry", "Acquisition", "AcquisitionSpec",
    "Roi", "ScanAnalysis", "ScanImage", "ScanSeries", "ScanSummary", "SnrResult", "StackSnr", "analyse_scan",
    "auto_rois", "distortion_pct", "ensure_same_acquisition", "find_phantom", "group_series", "hazen_rois",
    "load_dicom", "measure_geometry", "normalisation_factor", "acquisition_checks", "acquisition_conformance",
    "acquisition_differences", "raw_image_fields", "scan_checks", "snr_change_pct", "snr_single_image",
    "scan_messages", "snr_smoothed", "snr_stack", "snr_subtraction", "summarise", "subtraction_pair",
]
