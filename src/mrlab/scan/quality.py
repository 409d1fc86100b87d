"""Per-image and per-pair SNR figures, in stored and in rescaled pixel values (pure).

hazen measures the stored pixel values (DICOM PixelData as written); the modality rescale
(value = stored x RescaleSlope + RescaleIntercept, e.g. Philips 2.4679 and -5053) changes the
signal but not the noise by its intercept, so SNR in rescaled units differs wherever the
intercept is not 0. Both are computed here, each labelled; the M checks use the stored ones
(`PIXEL_VALUES_FOR_CHECKS`), which is what hazen, and so a QA physicist, compares against.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from mrlab.scan.acquisition import Acquisition
from mrlab.scan.phantom import Phantom, PhantomShape, Roi, find_phantom
from mrlab.scan.snr import SnrResult, normalisation_factor, place_rois, snr_single_image, snr_smoothed, snr_subtraction

if TYPE_CHECKING:  # series imports this module
    from mrlab.scan.series import ScanImage

PIXEL_VALUES_FOR_CHECKS = "stored"
PIXEL_VALUES_REASON = (
    "stored pixel values (DICOM PixelData as written), as hazen measures them, so SNR agrees "
    "with hazen on every vendor; the rescaled (physical) values add the RescaleIntercept to the "
    "signal but not to the noise, which moves SNR by a scanner-specific offset (Philips: -74 %)")


@dataclass(frozen=True, eq=False)
class ImageQuality:
    """One image's phantom centre and its single-image SNR figures (smoothed, air-noise)."""

    source: str
    series_uid: str
    series_number: int | None
    instance_number: int | None
    description: str
    slice_index: int
    orientation: str
    centre_px: tuple[int, int] | None  # (row, col), hazen's whole pixels
    normalisation_factor: float  # NaN when the protocol lacks a field (see notes)
    rescale_slope: float
    rescale_intercept: float
    kernel_px: int
    smoothed: SnrResult | None  # stored values
    smoothed_rescaled: SnrResult | None  # rescaled values (None when the rescale is identity)
    single_image: SnrResult | None
    notes: tuple[str, ...] = ()


@dataclass(frozen=True, eq=False)
class PairQuality:
    """Subtraction SNR of two repeated images: signal from the first, centre from the first."""

    signal_source: str
    second_source: str
    centre_px: tuple[int, int] | None
    normalisation_factor: float
    subtraction: SnrResult | None
    subtraction_rescaled: SnrResult | None
    notes: tuple[str, ...] = ()


def acquisition_factor(p: Acquisition) -> tuple[float, str]:
    """hazen's normalisation factor of a protocol, or NaN and why not."""
    try:
        return normalisation_factor(bandwidth_hz_per_px=p.bandwidth_hz_per_px, rows=p.rows, cols=p.cols,
                                    pixel_spacing_m=p.pixel_spacing_m, slice_thickness_m=p.slice_thickness_m,
                                    nsa=p.nsa, tr_s=p.tr_s), ""
    except ValueError as exc:
        return math.nan, f"normalised SNR not computed: {exc}"


def _norm(r: SnrResult, factor: float) -> SnrResult:
    return r.normalised(factor) if math.isfinite(factor) else r


def image_quality(image: ScanImage, slice_index: int, shape: PhantomShape, *, kernel_px: int = 9,
                  phantom: Phantom | None = None, rois: Sequence[Roi] | None = None,
                  centre_px: tuple[int, int] | None = None) -> ImageQuality:
    """SNR figures of one `ScanImage`: its own phantom centre (hazen finds it per image),
    hazen's five ROIs, smoothed SNR in stored and rescaled values, single-image SNR.

    `centre_px` (row, col) with `rois` skips the MagNET phantom search (the ACR tasks
    find their own centre); the single-image method then needs `phantom` for its air ROIs.
    Failures become notes (the figure is None), never exceptions: a person reads why.
    """
    notes: list[str] = []
    factor, why = acquisition_factor(image.acquisition)
    if why:
        notes.append(why)
    centre = centre_px
    use = list(rois) if rois is not None else None
    if phantom is None and not (centre_px is not None and use):
        try:
            phantom = find_phantom(image.pixels, shape)
        except ValueError as exc:
            notes.append(f"phantom not found: {exc}")
    if phantom is not None and centre is None:
        centre = phantom.centre_px
        if use is None:
            try:
                use = place_rois(phantom, image.pixels.shape)
            except ValueError as exc:
                notes.append(str(exc))
    smoothed = rescaled = single = None
    if use:
        try:
            smoothed = _norm(snr_smoothed(image.pixels, use, kernel_px), factor)
        except ValueError as exc:
            notes.append(f"smoothed SNR not computed: {exc}")
        if image.has_rescale:
            try:
                rescaled = _norm(snr_smoothed(image.rescaled_pixels, use, kernel_px), factor)
            except ValueError as exc:
                notes.append(f"smoothed SNR (rescaled values) not computed: {exc}")
        if phantom is not None:
            try:
                single = _norm(snr_single_image(image.pixels, use, phantom_mask=phantom.mask), factor)
            except ValueError as exc:
                notes.append(f"single-image SNR not computed: {exc}")
    return ImageQuality(image.source, image.series_uid, image.series_number, image.instance_number,
                        image.description, slice_index, image.acquisition.orientation, centre, factor,
                        image.rescale_slope, image.rescale_intercept, kernel_px, smoothed, rescaled, single,
                        tuple(notes))


def pair_quality(first: ScanImage, second: ScanImage, rois: Sequence[Roi] | None, centre_px: tuple[int, int] | None) -> PairQuality:
    """Subtraction SNR of two `ScanImage`s in stored and rescaled values (hazen: signal and
    ROIs from the first image, noise = SD(first - second) / sqrt(2))."""
    notes: list[str] = []
    factor, why = acquisition_factor(first.acquisition)
    if why:
        notes.append(why)
    sub = sub_rescaled = None
    if not rois:
        notes.append("subtraction SNR not computed: no ROIs (phantom not found on the first image)")
    else:
        try:
            sub = _norm(snr_subtraction(first.pixels, second.pixels, rois), factor)
        except ValueError as exc:
            notes.append(f"subtraction SNR not computed: {exc}")
        if sub is not None and (first.has_rescale or second.has_rescale):
            try:
                sub_rescaled = _norm(snr_subtraction(first.rescaled_pixels, second.rescaled_pixels, rois), factor)
            except ValueError as exc:
                notes.append(f"subtraction SNR (rescaled values) not computed: {exc}")
    return PairQuality(first.source, second.source, centre_px, factor, sub, sub_rescaled, tuple(notes))
