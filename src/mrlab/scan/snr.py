"""Signal-to-noise ratio of uniform-phantom MR images (NEMA MS 1, McCann 2013), pure numpy.

Three methods, each the mean over ROIs of (ROI mean signal / ROI noise SD):
- subtraction: two repeated acquisitions; noise = SD(img1 - img2) / sqrt(2) in each ROI.
- smoothed_subtraction: one image; noise = SD(img - box_k(img)) in each ROI (no sqrt(2),
  as hazen, its MATLAB reference and McCann 2013 do).
- single_image: one image; noise = SD of air ROIs in the corners, times the Rayleigh
  factor 0.655 for single-channel magnitude images (NEMA MS 1 method 4).
Conventions match hazen 2.0.0 (first image = signal, ddof=1, integer box filter on integer
images, ROI layout of `mrlab.scan.phantom.hazen_rois`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from mrlab.scan.phantom import Phantom, PhantomShape, Roi, background_rois, find_phantom, hazen_rois

Method = Literal["subtraction", "smoothed_subtraction", "single_image"]
METHODS: tuple[str, ...] = ("subtraction", "smoothed_subtraction", "single_image")
RAYLEIGH_FACTOR = 0.655  # SD of a Rayleigh background = 0.655 x the Gaussian sigma (NEMA MS 1)

# hazen's normalisation references: 30 kHz half-bandwidth, 1 cm^3 voxel, TR in s.
_REF_HALF_BANDWIDTH_HZ = 30e3
_REF_VOXEL_M3 = 1e-6


@dataclass(frozen=True)
class SnrResult:
    """SNR by one method, with the per-ROI figures it came from (unit: 1)."""

    method: str
    snr: float
    snr_per_roi: tuple[float, ...]
    signal_per_roi: tuple[float, ...]
    noise_per_roi: tuple[float, ...]
    rois: tuple[Roi, ...]
    noise_rois: tuple[Roi, ...] = ()
    normalisation_factor: float = math.nan

    @property
    def snr_normalised(self) -> float:
        return self.snr * self.normalisation_factor

    @property
    def sem(self) -> float:
        """Standard error of `snr` from the spread over ROIs (NaN with fewer than 2 ROIs)."""
        v = np.asarray(self.snr_per_roi)
        return float(v.std(ddof=1) / math.sqrt(v.size)) if v.size > 1 else math.nan

    @property
    def sampling_se(self) -> float:
        """Standard error of `snr` from estimating each noise SD with a finite number of
        pixels (relative SE 1/sqrt(2(n-1)) for white noise): a floor the ROI spread can
        understate with five ROIs. NaN when the ROIs are unknown."""
        if not self.rois or len(self.rois) != len(self.snr_per_roi):
            return math.nan
        per = np.asarray(self.snr_per_roi)
        if self.noise_rois:  # one noise estimate shared by every ROI
            n = sum(r.height * r.width for r in self.noise_rois) / len(self.noise_rois)
            return float(abs(per.mean()) / math.sqrt(2 * (n - 1) * len(self.noise_rois)))
        n_px = np.array([r.height * r.width for r in self.rois], dtype=np.float64)
        return float(np.sqrt(np.sum((per / np.sqrt(2 * (n_px - 1))) ** 2)) / per.size)

    def normalised(self, factor: float) -> SnrResult:
        if not (factor > 0 and math.isfinite(factor)):
            raise ValueError(f"factor must be finite and > 0, got {factor}")
        return replace(self, normalisation_factor=float(factor))


def auto_rois(image: np.ndarray, shape: PhantomShape) -> tuple[Phantom, list[Roi]]:
    """Find the phantom and place hazen's five 20x20 px ROIs on it."""
    phantom = find_phantom(image, shape)
    return phantom, place_rois(phantom, np.shape(image))


def place_rois(phantom: Phantom, image_shape: tuple[int, ...]) -> list[Roi]:
    """hazen's five ROIs around a found phantom; ValueError when they leave the image."""
    rois = hazen_rois(phantom.centre_px)
    try:
        _check_rois(rois, image_shape, "rois")
    except ValueError as exc:
        raise ValueError(f"the five-ROI layout (20 px squares at the centre and +-40 px diagonals) does not "
                         f"fit around the phantom centre {phantom.centre_px} (row, col): {exc}; "
                         "give the ROIs explicitly") from exc
    return rois


def snr_subtraction(image1: np.ndarray, image2: np.ndarray, rois: Sequence[Roi],
                    signal: Literal["first", "mean"] = "first") -> SnrResult:
    """Two-image subtraction SNR; signal from image1 (hazen) or from (image1+image2)/2 (NEMA)."""
    a = _image(image1, "image1")
    b = _image(image2, "image2")
    if a.shape != b.shape:
        raise ValueError(f"image1 {a.shape} and image2 {b.shape} must have the same shape")
    if signal not in ("first", "mean"):
        raise ValueError(f"signal must be 'first' or 'mean', got {signal!r}")
    _check_rois(rois, a.shape, "rois")
    if np.array_equal(a, b):
        raise ValueError("image1 and image2 are identical: the difference holds no noise "
                         "(the same acquisition uploaded twice?)")
    sig = a if signal == "first" else (a + b) / 2
    return _roi_snr("subtraction", sig, a - b, rois, 1 / math.sqrt(2))


def smoothed_noise(image: np.ndarray, kernel_px: int = 9) -> NDArray[np.float64]:
    """image - box_k(image) over the last two axes (zero padding, as hazen).

    Integer images are filtered in integers (scipy casts the box mean to int, dropping the
    fraction), which is what hazen does; float images in float.
    """
    if not (isinstance(kernel_px, (int, np.integer)) and kernel_px >= 3 and kernel_px % 2 == 1):
        raise ValueError(f"kernel_px must be an odd integer >= 3, got {kernel_px!r}")
    arr = np.asarray(image)
    size = (1,) * (arr.ndim - 2) + (kernel_px, kernel_px)
    if np.issubdtype(arr.dtype, np.integer):
        ints = arr.astype(np.int64)
        box: NDArray[np.int64] = ndimage.uniform_filter(ints, size, mode="constant")  # scipy is untyped
        return (ints - box).astype(np.float64)
    work = arr.astype(np.float64)
    mean: NDArray[np.float64] = ndimage.uniform_filter(work, size, mode="constant")
    return work - mean


def snr_smoothed(image: np.ndarray, rois: Sequence[Roi], kernel_px: int = 9) -> SnrResult:
    """Smoothed-subtraction SNR of one image (McCann 2013; 9 px head coil, 25 px body coil)."""
    raw = np.asarray(image)
    img = _image(raw, "image")
    _check_rois(rois, img.shape, "rois")
    return _roi_snr("smoothed_subtraction", img, smoothed_noise(raw, kernel_px), rois, 1.0)


def snr_single_image(image: np.ndarray, rois: Sequence[Roi], noise_rois: Sequence[Roi] | None = None,
                     phantom_mask: np.ndarray | None = None,
                     rayleigh_factor: float = RAYLEIGH_FACTOR) -> SnrResult:
    """NEMA single-image SNR: rayleigh_factor x mean signal / median SD of the air ROIs.

    The median over the corner ROIs resists one corner spoiled by ghosting. Valid for
    single-channel magnitude images; parallel imaging or background filtering bias it.
    """
    img = _image(image, "image")
    _check_rois(rois, img.shape, "rois")
    if not (0 < rayleigh_factor <= 1):
        raise ValueError(f"rayleigh_factor must be in (0, 1], got {rayleigh_factor}")
    if noise_rois is None:
        if phantom_mask is None:
            raise ValueError("noise_rois or phantom_mask is needed to place the air ROIs")
        noise_rois = background_rois(img.shape, np.asarray(phantom_mask, dtype=bool))
    noise_rois = list(noise_rois)
    if not noise_rois:
        raise ValueError("noise_rois: no air region clear of the phantom (field of view too tight "
                         "for the single-image method)")
    _check_rois(noise_rois, img.shape, "noise_rois")
    sds = np.array([r.take(img).std(ddof=1) for r in noise_rois])
    sd_bg = float(np.median(sds))
    if not sd_bg > 0:
        raise ValueError("noise_rois: the background has no noise (zero-filled or masked by the "
                         "scanner), the single-image method does not apply")
    sigma = sd_bg / rayleigh_factor
    signal = np.array([r.take(img).mean() for r in rois])
    per = signal / sigma
    return SnrResult("single_image", float(per.mean()), tuple(per.tolist()), tuple(signal.tolist()),
                     (sigma,) * len(rois), tuple(rois), tuple(noise_rois))


def normalisation_factor(*, bandwidth_hz_per_px: float, rows: int, cols: int,
                         pixel_spacing_m: tuple[float, float], slice_thickness_m: float,
                         nsa: float, tr_s: float) -> float:
    """hazen's SNR normalisation: sqrt(BW*cols/2 / 30 kHz) / (voxel / 1 cm^3) / sqrt(NSA*rows*TR/s)."""
    checks = dict(bandwidth_hz_per_px=bandwidth_hz_per_px, rows=rows, cols=cols,
                  slice_thickness_m=slice_thickness_m, nsa=nsa, tr_s=tr_s,
                  pixel_spacing_row_m=pixel_spacing_m[0], pixel_spacing_col_m=pixel_spacing_m[1])
    for name, v in checks.items():
        if v is None or not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be finite and > 0 to normalise SNR, got {v!r}")
    bw = math.sqrt(bandwidth_hz_per_px * cols / 2 / _REF_HALF_BANDWIDTH_HZ)
    volume = pixel_spacing_m[0] * pixel_spacing_m[1] * slice_thickness_m
    time_ = nsa * rows * tr_s
    if not (volume > 0 and math.isfinite(volume) and time_ > 0 and math.isfinite(time_)):
        raise ValueError(f"voxel volume {volume!r} m^3 and NSA x rows x TR {time_!r} s must be finite and > 0 "
                         "to normalise SNR (a spacing, thickness or timing field out of range)")
    factor = bw * (_REF_VOXEL_M3 / volume) / math.sqrt(time_)
    if not (factor > 0 and math.isfinite(factor)):
        raise ValueError(f"the normalisation factor is {factor!r}: the protocol fields are out of range")
    return factor


def _roi_snr(method: str, signal_img: np.ndarray, noise_img: np.ndarray, rois: Sequence[Roi],
             noise_scale: float) -> SnrResult:
    signal = np.array([r.take(signal_img).mean() for r in rois])
    noise = np.array([r.take(noise_img).std(ddof=1) for r in rois]) * noise_scale
    if not (noise > 0).all():
        bad = [i for i, n in enumerate(noise) if not n > 0]
        raise ValueError(f"rois {bad}: zero noise in the noise image, SNR undefined")
    per = signal / noise
    return SnrResult(method, float(per.mean()), tuple(per.tolist()), tuple(signal.tolist()),
                     tuple(noise.tolist()), tuple(rois))


def _image(image: np.ndarray, name: str) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim != 2:
        raise ValueError(f"{name} must be 2-D (rows, cols), got shape {img.shape}")
    img = img.astype(np.float64)
    if not np.isfinite(img).all():
        raise ValueError(f"{name} contains NaN or infinite pixels")
    return img


def _check_rois(rois: Sequence[Roi], shape: tuple[int, ...], name: str) -> None:
    if len(rois) == 0:
        raise ValueError(f"{name}: at least one ROI is needed")
    for i, r in enumerate(rois):
        if not isinstance(r, Roi):
            raise ValueError(f"{name}[{i}] must be a Roi, got {type(r).__name__}")
        if not r.within(shape):
            raise ValueError(f"{name}[{i}] {r} lies outside the {shape[-2]}x{shape[-1]} image "
                             "or is smaller than 2x2 px")


@dataclass(frozen=True)
class StackSnr:
    """Per-slice SNR of a multi-slice series (NaN where a method does not apply to a slice)."""

    subtraction: np.ndarray
    smoothed_subtraction: np.ndarray
    single_image: np.ndarray
    centres_px: np.ndarray  # (slices, 2) row, col
    notes: tuple[str, ...]


def snr_stack(stack1: np.ndarray, stack2: np.ndarray | None, shape: PhantomShape,
              kernel_px: int = 9) -> StackSnr:
    """SNR of every slice of (slices, rows, cols) stacks: one box filter and one difference
    over the whole stack, phantom detection and ROI statistics per slice."""
    s1 = np.asarray(stack1)
    if s1.ndim != 3 or s1.shape[0] == 0:
        raise ValueError(f"stack1 must be (slices, rows, cols), got shape {s1.shape}")
    if stack2 is not None and np.shape(stack2) != s1.shape:
        raise ValueError(f"stack2 shape {np.shape(stack2)} must equal stack1 shape {s1.shape}")
    n = s1.shape[0]
    smooth_noise = smoothed_noise(s1, kernel_px)
    diff = None if stack2 is None else s1.astype(np.float64) - np.asarray(stack2, dtype=np.float64)
    sub = np.full(n, np.nan)
    smo = np.full(n, np.nan)
    single = np.full(n, np.nan)
    centres = np.full((n, 2), -1, dtype=np.int64)
    notes = []
    for k in range(n):
        raw = s1[k]
        img = raw.astype(np.float64)
        try:
            phantom, rois = auto_rois(raw, shape)  # raw dtype: integer images blur as hazen's do
        except ValueError as exc:
            notes.append(f"slice {k}: {exc}")
            continue
        centres[k] = phantom.centre_px
        sig = np.array([r.take(img).mean() for r in rois])
        sd = np.array([r.take(smooth_noise[k]).std(ddof=1) for r in rois])
        if (sd > 0).all():
            smo[k] = float(np.mean(sig / sd))
        if diff is not None:
            dsd = np.array([r.take(diff[k]).std(ddof=1) for r in rois]) / math.sqrt(2)
            if (dsd > 0).all():
                sub[k] = float(np.mean(sig / dsd))
        try:
            single[k] = snr_single_image(img, rois, phantom_mask=phantom.mask).snr
        except ValueError as exc:
            notes.append(f"slice {k}: single image: {exc}")
    return StackSnr(sub, smo, single, centres, tuple(notes))
