"""ACR percent integral uniformity (PIU) on slice 7, as hazen 2.0.0 computes it (pure).

A ~1 cm^2 circular mean filter is run over the ~200 cm^2 circular ROI about the phantom
centre (pixels outside it count as 0); the smallest and largest filtered values whose
small ROI lies wholly inside the large one give PIU = 100 (1 - (max - min) / (max + min)).
Radii are whole pixels: ceil(sqrt(area / pi) / spacing).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

LARGE_ROI_CM2 = 200.0
SMALL_ROI_CM2 = 1.0


@dataclass(frozen=True)
class Uniformity:
    """PIU (%) with the means and centres (x = column, y = row) of the extreme small ROIs."""

    piu_pct: float
    min_mean: float
    max_mean: float
    min_xy_px: tuple[int, int]
    max_xy_px: tuple[int, int]
    centre_xy_px: tuple[int, int]
    large_radius_px: int
    small_radius_px: int


def roi_radius_px(area_cm2: float, spacing_mm: float) -> int:
    """hazen's compute_radius_from_area: ceil(sqrt(area / pi) x 10 mm/cm / spacing)."""
    if not (area_cm2 > 0 and spacing_mm > 0):
        raise ValueError(f"area_cm2 and spacing_mm must be > 0, got {area_cm2}, {spacing_mm}")
    return int(math.ceil(math.sqrt(area_cm2 / math.pi) * 10 / spacing_mm))


def disc(shape: tuple[int, int], radius: float, cx: float, cy: float) -> np.ndarray:
    """(x - cx)^2 + (y - cy)^2 <= r^2 on the 0-based pixel grid."""
    y, x = np.ogrid[: shape[0], : shape[1]]
    return (x - cx) ** 2 + (y - cy) ** 2 <= radius ** 2


def integral_uniformity(image: np.ndarray, centre_xy_px: tuple[int, int], spacing_mm: float) -> Uniformity:
    """PIU of one slice about the phantom centre; spacing_mm is hazen's dx (PixelSpacing[0])."""
    img = np.asarray(image, dtype=np.float64)
    if img.ndim != 2:
        raise ValueError(f"image must be 2-D, got shape {img.shape}")
    cx, cy = centre_xy_px
    r_large = roi_radius_px(LARGE_ROI_CM2, spacing_mm)
    r_small = roi_radius_px(SMALL_ROI_CM2, spacing_mm)
    large = disc(img.shape, r_large, cx, cy)
    valid = disc(img.shape, r_large - r_small, cx, cy)
    kernel = disc((2 * r_small + 1, 2 * r_small + 1), r_small, r_small, r_small).astype(np.float64)
    kernel /= kernel.sum()
    means = signal.oaconvolve(np.where(large, img, 0.0), kernel, mode="same")
    if not valid.any():
        raise ValueError("the uniformity ROI lies outside the image")
    vals = np.where(valid, means, np.nan)
    i_min, i_max = int(np.nanargmin(vals)), int(np.nanargmax(vals))
    lo, hi = float(vals.flat[i_min]), float(vals.flat[i_max])
    if not hi + lo > 0:
        raise ValueError("no signal inside the uniformity ROI")
    w = img.shape[1]
    return Uniformity(100.0 * (1.0 - (hi - lo) / (hi + lo)), lo, hi, (i_min % w, i_min // w),
                      (i_max % w, i_max // w), (cx, cy), r_large, r_small)
