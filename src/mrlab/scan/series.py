"""Images, series and per-configuration analysis of an MR phantom scan (pure).

`ScanImage`/`ScanSeries` are filled by the DICOM edge (`mrlab.scan.dicom`); everything
here works on their numpy pixels and SI protocol. `analyse_scan` turns the series of one
robot configuration into SNR by every applicable method plus the phantom geometry.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from mrlab.errors import BadUpload
from mrlab.kinds import SCAN_CONFIGURATIONS
from mrlab.scan.acquisition import Acquisition, acquisition_differences
from mrlab.scan.acr.analysis import (
    ACR_SNR_KERNEL_PX,
    SLICE_SNR,
    AcrAnalysis,
    acr_refusal,
    analyse_acr,
    analyse_localiser,
    looks_like_acr,
)
from mrlab.scan.acr.mask import acr_mask, find_acr_phantom
from mrlab.scan.acr.sagittal import SagittalLength
from mrlab.scan.distortion import PhantomGeometry, distortion_pct, measure_geometry
from mrlab.scan.phantom import Phantom, PhantomShape, Roi, find_phantom, hazen_rois, shape_for_orientation
from mrlab.scan.quality import ImageQuality, PairQuality, image_quality, pair_quality
from mrlab.scan.snr import SnrResult, place_rois

CONFIGURATIONS: tuple[str, ...] = SCAN_CONFIGURATIONS


@dataclass(frozen=True, eq=False)
class ScanImage:
    """One decoded 2-D image with its protocol and identity.

    `pixels` are the stored values (what hazen measures); the DICOM modality rescale
    (value = stored x rescale_slope + rescale_intercept) gives `rescaled_pixels`.
    """

    pixels: np.ndarray
    acquisition: Acquisition
    source: str  # file name, or "archive.zip:member"
    series_uid: str
    study_uid: str
    sop_uid: str
    series_number: int | None
    instance_number: int | None
    description: str
    orientation_cosines: tuple[float, ...]
    position_m: tuple[float, float, float] | None
    acquired_ns: int | None = None  # acquisition time, ns since the Unix epoch (UTC unless the header says)
    acquisition_number: int | None = None  # DICOM AcquisitionNumber: tells repeated acquisitions apart
    rescale_slope: float = 1.0
    rescale_intercept: float = 0.0

    @property
    def has_rescale(self) -> bool:
        return self.rescale_slope != 1.0 or self.rescale_intercept != 0.0

    @property
    def rescaled_pixels(self) -> np.ndarray:
        """Pixels in rescaled (physical, modality LUT) units; the stored array when identity."""
        if not self.has_rescale:
            return self.pixels
        return self.pixels.astype(np.float64) * self.rescale_slope + self.rescale_intercept

    def slice_location_m(self) -> float:
        """Position along the slice normal (m); NaN when the header has no position."""
        if self.position_m is None or len(self.orientation_cosines) != 6:
            return math.nan
        c = np.asarray(self.orientation_cosines)
        return float(np.dot(np.cross(c[:3], c[3:]), self.position_m))


@dataclass(frozen=True, eq=False)
class ScanSeries:
    """The images of one DICOM series, sorted by slice position then instance number."""

    series_uid: str
    study_uid: str
    series_number: int | None
    description: str
    acquisition: Acquisition
    images: tuple[ScanImage, ...]

    @property
    def stack(self) -> np.ndarray:
        """Pixels as (slices, rows, cols)."""
        return np.stack([im.pixels for im in self.images])

    @property
    def sources(self) -> tuple[str, ...]:
        return tuple(im.source for im in self.images)


def group_series(images: Iterable[ScanImage]) -> list[ScanSeries]:
    """Group images by SeriesInstanceUID; every image of a series must share its protocol."""
    by_uid: dict[str, list[ScanImage]] = defaultdict(list)
    for im in images:
        by_uid[im.series_uid].append(im)
    if not by_uid:
        raise BadUpload("no DICOM image in the upload")
    out = []
    for uid, ims in by_uid.items():
        ims.sort(key=lambda im: (_nan_last(im.slice_location_m()), im.instance_number or 0, im.source))
        first = ims[0]
        for im in ims[1:]:
            diff = acquisition_differences(first.acquisition, im.acquisition)
            if diff:
                raise BadUpload(f"images of series {uid} differ in protocol from {first.source}: "
                                + "; ".join(diff), file=im.source)
            if im.pixels.shape != first.pixels.shape:
                raise BadUpload(f"image size {im.pixels.shape} differs from {first.pixels.shape} "
                                f"of {first.source} in the same series", file=im.source)
        out.append(ScanSeries(uid, first.study_uid, first.series_number, first.description,
                              first.acquisition, tuple(ims)))
    out.sort(key=lambda s: (s.series_number if s.series_number is not None else 1 << 30, s.sources[0]))
    return out


def _nan_last(x: float) -> float:
    return math.inf if math.isnan(x) else x


class SeriesView(Protocol):
    """What comparing two series' protocols reads: a `ScanSeries`, or the series of the
    evidence a run file keeps (`scan.evidence.EvidenceSeries`)."""

    @property
    def acquisition(self) -> Acquisition: ...

    @property
    def sources(self) -> tuple[str, ...]: ...


def ensure_same_acquisition(a: SeriesView, b: SeriesView, what: str = "series") -> None:
    """BadUpload naming both files when two series were acquired with different protocols."""
    diff = acquisition_differences(a.acquisition, b.acquisition)
    if diff:
        raise BadUpload(f"{what} protocols differ from {a.sources[0]}: " + "; ".join(diff),
                        file=b.sources[0])


def subtraction_pair(series: Sequence[ScanSeries]) -> tuple[ScanSeries, ScanSeries]:
    """The two repeated acquisitions for the subtraction method.

    Either two series with the same protocol and slice count (first = signal, by series
    number as hazen's sorted file order), or one series holding every slice twice.
    """
    if len(series) == 2:
        a, b = series
        ensure_same_acquisition(a, b, "repeated acquisitions' ")
        if len(a.images) != len(b.images):
            raise BadUpload(f"the repeated acquisitions have {len(a.images)} and {len(b.images)} slices",
                            file=b.sources[0])
        return a, b
    if len(series) == 1:
        s = series[0]
        locs = np.array([im.slice_location_m() for im in s.images])
        n = len(s.images)
        if n >= 2 and n % 2 == 0 and np.isfinite(locs).all():
            first, second = s.images[0::2], s.images[1::2]
            if np.allclose(locs[0::2], locs[1::2], atol=1e-6):
                def mk(ims: Sequence[ScanImage]) -> ScanSeries:
                    return ScanSeries(s.series_uid, s.study_uid, s.series_number, s.description,
                                      s.acquisition, tuple(ims))
                return mk(first), mk(second)
        raise BadUpload(f"the subtraction method needs a pair of repeated acquisitions; got one series "
                        f"of {n} image(s) with no repeated slice", file=s.sources[0])
    listing = "; ".join(f"#{x.series_number} {x.description!r} ({len(x.images)} image(s))" for x in series)
    raise BadUpload(f"the subtraction method needs exactly two repeated series, got {len(series)}"
                    + (f": {listing}; upload each configuration's repeats on their own" if series else ""),
                    file=series[0].sources[0] if series else None)


@dataclass(frozen=True, eq=False)
class ScanAnalysis:
    """SNR by every applicable method and the phantom geometry for one configuration."""

    configuration: str
    series: tuple[ScanSeries, ...]
    acquisition: Acquisition
    slice_index: int
    phantom: Phantom
    snr: dict[str, SnrResult]
    geometry: PhantomGeometry | None
    notes: tuple[str, ...] = field(default=())
    repeat_geometry: PhantomGeometry | None = None  # the pair's second image: repeatability
    images: tuple[ImageQuality, ...] = ()  # every analysed image (the pair's both), stored + rescaled
    pairs: tuple[PairQuality, ...] = ()  # the subtraction pair, stored + rescaled
    acr: AcrAnalysis | None = None  # hazen's ACR tasks, for an axial ACR series

    def repeatability_pct(self) -> dict[str, float]:
        """|extent difference| between the two repeats, % per axis (empty without a pair)."""
        if self.geometry is None or self.repeat_geometry is None:
            return {}
        return {a: abs(v) for a, v in distortion_pct(self.repeat_geometry, self.geometry).items()}

    @property
    def image(self) -> np.ndarray:
        return self.series[0].images[self.slice_index].pixels


def analyse_scan(series: Sequence[ScanSeries], configuration: str, *, shape: PhantomShape | None = None,
                 rois: Sequence[Roi] | None = None, slice_index: int | None = None,
                 kernel_px: int = 9, require_pair: bool = False, acr: bool | None = None) -> ScanAnalysis:
    """Analyse one configuration: subtraction SNR if a pair is present, smoothed and
    single-image SNR of the first image, all normalised, and the phantom geometry.

    An axial ACR series (acr=None: detected; True: required; False: never) is analysed as
    hazen's ACR tasks do (`mrlab.scan.acr`): SNR on slice 7 (25 px kernel), geometry on
    slice 1, plus the ACR lengths, uniformity and ghosting in `ScanAnalysis.acr`.

    `series` is what `group_series` returned for that configuration's upload. Errors in
    the input (non-MR, protocol mismatch, no phantom) raise BadUpload naming the file; so
    does a single acquisition when `require_pair` (otherwise its notes say why the
    subtraction method is missing).
    """
    if configuration not in CONFIGURATIONS:
        raise ValueError(f"configuration must be one of {CONFIGURATIONS}, got {configuration!r}")
    if not series:
        raise BadUpload(f"no image series for configuration {configuration!r}")
    for s in series:
        if s.acquisition.modality.upper() != "MR":
            raise BadUpload(f"modality is {s.acquisition.modality!r}, not MR", file=s.sources[0])
    notes: list[str] = []
    pair: tuple[ScanSeries, ScanSeries] | None
    try:
        pair = subtraction_pair(series)
    except BadUpload as exc:
        if len(series) > 1 or require_pair:
            raise
        pair = None
        notes.append(f"subtraction SNR not computed: {exc.reason}")
    first = pair[0] if pair else series[0]
    proto = first.acquisition
    if acr is not False and rois is None and slice_index is None:
        found = _acr_or_none(first, pair, acr, notes)
        if found is not None:
            return _acr_scan_analysis(configuration, first, pair, found, notes)
    idx = len(first.images) // 2 if slice_index is None else slice_index
    if not 0 <= idx < len(first.images):
        raise ValueError(f"slice_index must be in [0, {len(first.images)}), got {slice_index}")
    img1 = first.images[idx]
    try:
        shp = shape or shape_for_orientation(proto.orientation)
    except ValueError:
        shp = "circle"
        notes.append(f"{proto.orientation} orientation: phantom centre taken from its enclosing circle")
    try:
        phantom = find_phantom(img1.pixels, shp)
    except ValueError as exc:
        raise BadUpload(f"phantom not found: {exc}", file=img1.source) from exc
    if rois is None:
        try:
            auto = place_rois(phantom, img1.pixels.shape)
        except ValueError as exc:
            raise BadUpload(str(exc), file=img1.source) from exc
    use = list(rois) if rois is not None else auto
    if rois is not None:
        if not use:
            raise ValueError("rois: give at least one ROI, or None for automatic placement")
        for i, r in enumerate(use):
            if not isinstance(r, Roi) or not r.within(img1.pixels.shape):
                raise ValueError(f"rois[{i}] {r!r} is not a Roi inside the {img1.pixels.shape} image")
    q1 = image_quality(img1, idx, shp, kernel_px=kernel_px, phantom=phantom, rois=use)
    images = [q1]
    pairs: list[PairQuality] = []
    results: dict[str, SnrResult] = {}
    notes.extend(q1.notes)
    if pair:
        img2 = pair[1].images[idx]
        q2 = image_quality(img2, idx, shp, kernel_px=kernel_px, rois=rois)  # its own centre, as hazen
        images.append(q2)
        notes.extend(f"{img2.source}: {n}" for n in q2.notes if not n.startswith("normalised SNR"))
        pq = pair_quality(img1, img2, use, phantom.centre_px)
        pairs.append(pq)
        notes.extend(n for n in pq.notes if not n.startswith("normalised SNR"))
        if pq.subtraction is not None:
            results["subtraction"] = pq.subtraction
    if q1.smoothed is not None:
        results["smoothed_subtraction"] = q1.smoothed
    if q1.single_image is not None:
        results["single_image"] = q1.single_image
    if not results:
        raise BadUpload("no SNR method applies: " + "; ".join(notes), file=img1.source)
    try:
        geometry = measure_geometry(img1.pixels, phantom, proto.pixel_spacing_m, img1.orientation_cosines)
    except ValueError as exc:
        geometry = None
        notes.append(f"geometry not measured: {exc}")
    repeat = None
    if pair and geometry is not None:
        img2 = pair[1].images[idx]
        try:
            repeat = measure_geometry(img2.pixels, find_phantom(img2.pixels, shp), proto.pixel_spacing_m,
                                      img2.orientation_cosines)
        except ValueError as exc:
            notes.append(f"repeat geometry not measured: {exc}")
    return ScanAnalysis(configuration, tuple(pair) if pair else (first,), proto, idx, phantom,
                        results, geometry, tuple(notes), repeat, tuple(images), tuple(pairs))


def _acr_or_none(first: ScanSeries, pair: tuple[ScanSeries, ScanSeries] | None, required: bool | None,
                 notes: list[str]) -> AcrAnalysis | None:
    """hazen's ACR analysis of the series, or None (with a note when it was asked for or
    the series looked like one and was not)."""
    why = acr_refusal(first.images)
    if why and len(first.images) == 1 and first.acquisition.orientation == "sagittal":
        from mrlab.scan.hazen_centre import cv2_errors  # deferred: import cycle scan.series -> scan -> scan.series

        refusals: tuple[type[BaseException], ...] = (ValueError, RuntimeError, *cv2_errors())
        try:
            return analyse_localiser(first.images[0])
        except refusals as exc:
            if required:
                raise BadUpload(f"ACR sagittal localiser not measured: {exc}", file=first.sources[0]) from exc
            return None
    if why:
        if required:
            raise BadUpload(f"not an axial ACR series: {why}", file=first.sources[0])
        return None
    from mrlab.scan.hazen_centre import cv2_errors  # deferred: import cycle scan.series -> scan -> scan.series

    failures: tuple[type[BaseException], ...] = (ValueError, *cv2_errors())
    try:
        res = analyse_acr(first.images, pair[1].images if pair else None)
    except failures as exc:
        if required:
            raise BadUpload(f"ACR analysis failed: {exc}", file=first.sources[0]) from exc
        return None
    ok, reason = looks_like_acr(res)
    if not ok:
        if required:
            raise BadUpload(f"not an ACR phantom: {reason}", file=first.sources[0])
        return None
    return res


def _acr_scan_analysis(configuration: str, first: ScanSeries, pair: tuple[ScanSeries, ScanSeries] | None,
                       res: AcrAnalysis, notes: list[str]) -> ScanAnalysis:
    """ScanAnalysis of an axial ACR series: the SNR figures are hazen's ACR SNR on slice 7
    (M2 compares those), the M3 geometry is measured on slice 1 about hazen's ACR centre."""
    if res.sagittal is not None:
        return _localiser_scan_analysis(configuration, first, res, res.sagittal, notes)
    by_source = {im.source: k for k, im in enumerate(first.images)}
    k7 = by_source[res.sources[SLICE_SNR]]
    im7 = first.images[k7]
    spacing_mm = (first.acquisition.pixel_spacing_m[0] * 1e3, first.acquisition.pixel_spacing_m[1] * 1e3)
    snr = res.snr
    centre = (snr.centre_xy_px[1], snr.centre_xy_px[0]) if snr else None
    rois7 = hazen_rois(centre) if centre else None
    images = [image_quality(im7, k7, "circle", kernel_px=ACR_SNR_KERNEL_PX, rois=rois7, centre_px=centre)]
    pairs: list[PairQuality] = []
    if pair and snr is not None and snr.pair is not None:
        im7b = pair[1].images[k7]
        try:
            p7b = find_acr_phantom(im7b.pixels, spacing_mm)
            c2 = (p7b.centre_y_px, p7b.centre_x_px)
            images.append(image_quality(im7b, k7, "circle", kernel_px=ACR_SNR_KERNEL_PX, rois=hazen_rois(c2),
                                        centre_px=c2))
        except ValueError as exc:
            notes.append(f"{im7b.source}: ACR phantom not found: {exc}")
        pairs.append(snr.pair)
    results: dict[str, SnrResult] = {}
    if pairs and pairs[0].subtraction is not None:
        results["subtraction"] = pairs[0].subtraction
    if images[0].smoothed is not None:
        results["smoothed_subtraction"] = images[0].smoothed
    if not results:
        raise BadUpload("no SNR method applies to the ACR series: " + "; ".join(res.notes), file=im7.source)
    notes.extend(res.notes)
    k1 = by_source[res.sources[0]]
    im1 = first.images[k1]
    geometry = repeat = None
    known = dict(res.phantoms)
    try:
        p1 = known.get(im1.source) or find_acr_phantom(im1.pixels, spacing_mm)
        ph = Phantom(float(p1.centre_y_px), float(p1.centre_x_px), "circle", p1.mask, math.nan,
                     how="hazen ACR centre", hazen_centre=(p1.centre_y_px, p1.centre_x_px))
        geometry = measure_geometry(im1.pixels, ph, first.acquisition.pixel_spacing_m, im1.orientation_cosines)
        if pair:
            im1b = pair[1].images[k1]
            p1b = find_acr_phantom(im1b.pixels, spacing_mm)
            phb = Phantom(float(p1b.centre_y_px), float(p1b.centre_x_px), "circle", p1b.mask, math.nan,
                          how="hazen ACR centre", hazen_centre=(p1b.centre_y_px, p1b.centre_x_px))
            repeat = measure_geometry(im1b.pixels, phb, first.acquisition.pixel_spacing_m, im1b.orientation_cosines)
    except ValueError as exc:
        notes.append(f"geometry not measured on slice 1: {exc}")
        ph = None
    phantom = ph if ph is not None else Phantom(math.nan, math.nan, "circle", np.zeros(im7.pixels.shape, bool),
                                                math.nan, how="not found")
    return ScanAnalysis(configuration, (pair[0], pair[1]) if pair else (first,), first.acquisition, k7, phantom,
                        results, geometry, tuple(notes), repeat, tuple(images), tuple(pairs), res)


def _localiser_scan_analysis(configuration: str, first: ScanSeries, res: AcrAnalysis, sagittal: SagittalLength,
                             notes: list[str]) -> ScanAnalysis:
    """An ACR sagittal localiser: no SNR (a localiser is not an SNR scan), hazen's
    superior-inferior length in `acr.sagittal`, M3 geometry through its rectangle centre."""
    im = first.images[0]
    cx, cy = sagittal.centre_xy_px
    notes.extend(res.notes)
    notes.append("SNR not computed: a localiser is not an SNR acquisition")

    ph = Phantom(float(cy), float(cx), "rectangle", acr_mask(im.pixels), math.nan, how="hazen localiser centre",
                 hazen_centre=(cy, cx))
    try:
        geometry = measure_geometry(im.pixels, ph, first.acquisition.pixel_spacing_m, im.orientation_cosines)
    except ValueError as exc:
        geometry = None
        notes.append(f"geometry not measured: {exc}")
    return ScanAnalysis(configuration, (first,), first.acquisition, 0, ph, {}, geometry, tuple(notes), None, (), (), res)
