"""An axial ACR series end to end, as hazen 2.0.0's ACR tasks run it (pure: images in).

Slices are sorted by position (`group_series`) and reversed when only the last one shows
slice 1's small ring (hazen's `order_phantom_slices`). Slice 1 and 5 give the geometric
accuracy, slice 7 the SNR (25 px smoothing kernel; subtraction with a second series),
uniformity and ghosting. Each measurement that cannot be made leaves its field None and
says why in `notes`; a series that is not an axial ACR series is refused (ValueError).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING

from mrlab.scan.acr.geometry import DistortionMetrics, SliceLengths, distortion_metrics, slice_lengths
from mrlab.scan.acr.ghosting import Ghosting, signal_ghosting
from mrlab.scan.acr.mask import NOMINAL_DIAMETER_MM, AcrPhantom, check_spacing, find_acr_phantom
from mrlab.scan.acr.sagittal import NOMINAL_LENGTH_MM, SagittalLength, sagittal_length
from mrlab.scan.acr.uniformity import Uniformity, integral_uniformity
from mrlab.scan.phantom import hazen_rois
from mrlab.scan.quality import PairQuality, acquisition_factor, pair_quality
from mrlab.scan.snr import SnrResult, snr_smoothed

if TYPE_CHECKING:
    from concurrent.futures import ThreadPoolExecutor

    from mrlab.scan.series import ScanImage  # series imports this module

ACR_SLICES = 11
MIN_SLICES = 7  # slice 7 carries SNR, uniformity and ghosting
ACR_SNR_KERNEL_PX = 25  # hazen's ACR SNR smoothing kernel
SLICE_GEOMETRY = (0, 4)  # slices 1 and 5
SLICE_SNR = 6  # slice 7
MEASURED = (*SLICE_GEOMETRY, SLICE_SNR)
_POOL: list[ThreadPoolExecutor] = []


def _pool() -> ThreadPoolExecutor:
    """A small shared thread pool for the per-slice OpenCV work (created on first use)."""
    if not _POOL:

        _POOL.append(ThreadPoolExecutor(max_workers=3, thread_name_prefix="mrlab-acr"))
    return _POOL[0]


@dataclass(frozen=True, eq=False)
class AcrGeometry:
    """Geometric accuracy: lengths on slices 1 and 5 and the distortion metrics over all six."""

    slice1: SliceLengths
    slice5: SliceLengths
    slice1_source: str
    slice5_source: str
    slice1_centre_xy_px: tuple[int, int]
    slice5_centre_xy_px: tuple[int, int]
    distortion: DistortionMetrics


@dataclass(frozen=True, eq=False)
class AcrSnr:
    """ACR SNR on slice 7: smoothing (25 px kernel) and, with a second series, subtraction."""

    source: str
    centre_xy_px: tuple[int, int]
    normalisation_factor: float
    smoothed: SnrResult | None
    smoothed_rescaled: SnrResult | None
    pair: PairQuality | None


@dataclass(frozen=True, eq=False)
class AcrAnalysis:
    """Everything hazen's axial ACR tasks measure on one series (None = not measured, see notes)."""

    sources: tuple[str, ...]  # in slice order (slice 1 first)
    reversed_order: bool
    geometry: AcrGeometry | None
    snr: AcrSnr | None
    uniformity: Uniformity | None
    uniformity_source: str
    ghosting: Ghosting | None
    notes: tuple[str, ...] = ()
    phantoms: tuple[tuple[str, AcrPhantom], ...] = ()  # (source, phantom) of the slices measured
    sagittal: SagittalLength | None = None  # a sagittal localiser's superior-inferior length


def analyse_localiser(image: ScanImage) -> AcrAnalysis:
    """hazen's sagittal localiser task on one sagittal `ScanImage` (ValueError if it
    cannot be measured or does not look like the ACR phantom's 148 mm)."""
    if image.acquisition.orientation != "sagittal":
        raise ValueError(f"a sagittal localiser is needed, got a {image.acquisition.orientation} image")
    spacing_mm = check_spacing(tuple(v * 1e3 for v in image.acquisition.pixel_spacing_m))
    length = sagittal_length(image.pixels, spacing_mm)
    if abs(length.length_m * 1e3 - NOMINAL_LENGTH_MM) > 0.1 * NOMINAL_LENGTH_MM:
        raise ValueError(f"length {length.length_m * 1e3:.1f} mm is more than 10 % from the ACR phantom's "
                         f"{NOMINAL_LENGTH_MM:g} mm")
    note = ("sagittal localiser: hazen's sagittal length task; geometric accuracy on slices 1 and 5, SNR, "
            "uniformity and ghosting need the axial 11-slice series")
    return AcrAnalysis((image.source,), False, None, None, None, image.source, None, (note,), (), length)


def acr_refusal(images: Sequence[ScanImage]) -> str:
    """Why `images` (one series' ScanImages, sorted by position) is not an axial ACR
    series hazen's axial tasks apply to, or "" when it is."""
    if not images:
        return "no images"
    o = images[0].acquisition.orientation
    if o != "transverse":
        what = "a sagittal localiser" if o == "sagittal" and len(images) == 1 else f"a {o} series"
        return (f"{what}: hazen's ACR geometric accuracy, SNR, uniformity and ghosting need the axial "
                f"{ACR_SLICES}-slice ACR series")
    if len(images) < MIN_SLICES:
        return (f"{len(images)} slice(s): the axial ACR series has {ACR_SLICES} (slices 1, 5 and 7 are "
                "measured)")
    return ""


def looks_like_acr(res: AcrAnalysis, tolerance_pct: float = 10.0) -> tuple[bool, str]:
    """Is what analyse_acr found the ACR phantom: every length within tolerance of 190 mm?"""
    if res.geometry is None:
        return False, "no phantom lengths measured: " + "; ".join(res.notes)
    lengths = res.geometry.slice1.values_m() + res.geometry.slice5.values_m()
    off = [v * 1e3 for v in lengths if abs(v * 1e3 - NOMINAL_DIAMETER_MM) > NOMINAL_DIAMETER_MM * tolerance_pct / 100]
    if off:
        return False, (f"lengths {', '.join(f'{v:.1f}' for v in off)} mm are more than {tolerance_pct:g} % from "
                       f"the ACR phantom's {NOMINAL_DIAMETER_MM:g} mm")
    return True, ""


def order_slices(images: Sequence[ScanImage], dx_mm: float) -> tuple[list[ScanImage], bool, str]:
    """hazen's order_phantom_slices: reverse when only the last slice shows slice 1's ring."""
    from mrlab.scan.hazen_centre import (  # deferred: import cycle scan.acr.analysis -> scan -> scan.series -> scan.acr.analysis
        HAVE_CV2,
        has_small_circle,
    )

    ims = list(images)
    if not HAVE_CV2:
        return ims, False, "slice order by position only (OpenCV absent: slice 1's ring not looked for)"
    first, last = _pool().map(lambda im: has_small_circle(im.pixels, dx_mm), (ims[0], ims[-1]))
    if last and not first:
        return ims[::-1], True, "slice order reversed: slice 1's ring is on the last slice by position"
    return ims, False, ""


def analyse_acr(images: Sequence[ScanImage], second: Sequence[ScanImage] | None = None) -> AcrAnalysis:
    """hazen's axial ACR tasks on one series (`ScanImage`s sorted by position); `second`,
    a repeat of the same series, adds the subtraction SNR on slice 7."""
    why = acr_refusal(images)
    if why:
        raise ValueError(f"not an axial ACR series: {why}")
    proto = images[0].acquisition
    spacing_mm = check_spacing(tuple(v * 1e3 for v in proto.pixel_spacing_m))
    ims, rev, order_note = order_slices(images, spacing_mm[0])
    notes = [order_note] if order_note else []
    if len(ims) != ACR_SLICES:
        notes.append(f"{len(ims)} slices, the ACR series has {ACR_SLICES}: slices counted from the first")
    phantoms: dict[int, AcrPhantom] = {}

    def find(k: int) -> AcrPhantom | ValueError:
        try:
            return find_acr_phantom(ims[k].pixels, spacing_mm)
        except ValueError as exc:
            return exc

    # slices 1, 5 and 7 at once: OpenCV's Hough transform releases the GIL
    found = dict(zip(MEASURED, _pool().map(find, MEASURED)))

    def phantom(k: int) -> AcrPhantom | None:
        if k not in phantoms:
            got = found[k] if k in found else find(k)
            if isinstance(got, ValueError):
                notes.append(f"slice {k + 1} ({ims[k].source}): phantom not found: {got}")
                return None
            phantoms[k] = got
            notes.extend(f"slice {k + 1}: {n}" for n in got.notes)
        return phantoms[k]

    geometry = None
    p1, p5 = phantom(SLICE_GEOMETRY[0]), phantom(SLICE_GEOMETRY[1])
    if p1 is not None and p5 is not None:
        try:
            l1 = slice_lengths(p1, spacing_mm, diagonals=False)
            l5 = slice_lengths(p5, spacing_mm, diagonals=True)
            geometry = AcrGeometry(l1, l5, ims[0].source, ims[4].source, p1.centre_xy, p5.centre_xy,
                                   distortion_metrics(l1.values_m() + l5.values_m()))
        except ValueError as exc:
            notes.append(f"geometric accuracy not measured: {exc}")
    snr = uniformity = ghosting = None
    p7 = phantom(SLICE_SNR)
    im7 = ims[SLICE_SNR]
    if p7 is not None:
        snr = _snr(im7, p7, None if second is None else _slice7(second, spacing_mm[0], notes), notes)
        try:
            uniformity = integral_uniformity(im7.pixels, p7.centre_xy, spacing_mm[0])
        except ValueError as exc:
            notes.append(f"uniformity not measured: {exc}")
        try:
            ghosting = signal_ghosting(im7.pixels, p7.mask, p7.centre_xy, spacing_mm)
        except ValueError as exc:
            notes.append(f"ghosting not measured: {exc}")
    return AcrAnalysis(tuple(im.source for im in ims), rev, geometry, snr, uniformity, im7.source, ghosting,
                       tuple(notes), tuple((ims[k].source, p) for k, p in sorted(phantoms.items())))


def _slice7(second: Sequence[ScanImage], dx_mm: float, notes: list[str]) -> ScanImage | None:
    why = acr_refusal(second)
    if why:
        notes.append(f"subtraction SNR not computed: the second series is not an axial ACR series: {why}")
        return None
    ims, _, _ = order_slices(second, dx_mm)
    return ims[SLICE_SNR]


def _snr(im7: ScanImage, p7: AcrPhantom, im7b: ScanImage | None, notes: list[str]) -> AcrSnr | None:
    """hazen ACRSNR: five 20 px ROIs about the Hough centre of slice 7."""
    cx, cy = p7.centre_xy
    rois = hazen_rois((cy, cx))
    if not all(r.within(im7.pixels.shape) for r in rois):
        notes.append("ACR SNR not computed: the five ROIs do not fit in the image about the phantom centre")
        return None
    factor, why = acquisition_factor(im7.acquisition)
    if why:
        notes.append(f"ACR SNR: {why}")
    smoothed = rescaled = None
    try:
        smoothed = snr_smoothed(im7.pixels, rois, ACR_SNR_KERNEL_PX)
        smoothed = smoothed.normalised(factor) if math.isfinite(factor) else smoothed
        if im7.has_rescale:
            rescaled = snr_smoothed(im7.rescaled_pixels, rois, ACR_SNR_KERNEL_PX)
            rescaled = rescaled.normalised(factor) if math.isfinite(factor) else rescaled
    except ValueError as exc:
        notes.append(f"ACR smoothed SNR not computed: {exc}")
    pair = None
    if im7b is not None:
        if im7b.pixels.shape != im7.pixels.shape:
            notes.append(f"subtraction SNR not computed: slice 7 shapes differ ({im7.pixels.shape} vs "
                         f"{im7b.pixels.shape})")
        else:
            pair = pair_quality(im7, im7b, rois, (cy, cx))
            notes.extend(f"ACR {n}" for n in pair.notes if not n.startswith("normalised SNR"))
    return AcrSnr(im7.source, (cx, cy), factor, smoothed, rescaled, pair)


