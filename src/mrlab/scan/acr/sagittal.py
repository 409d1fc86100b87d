"""ACR sagittal localiser: the phantom's superior-inferior length, as hazen 2.0.0's
acr_sagittal_geometric_accuracy task measures it (pure: array in, length out).

Centre: the bounding box of the largest rectangle OpenCV finds (Canny edges of the
normalised, Gaussian-smoothed image). Length: the vertical extent of hazen's phantom mask
along the column 15 mm left of that centre, averaged over ten mask thresholds from 5 % to
9 % of the maximum (nominal 148 mm for the large phantom). Needs OpenCV.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mrlab.scan.acr.mask import acr_mask, check_spacing

NOMINAL_LENGTH_MM = 148.0
THRESHOLDS = tuple(float(t) for t in np.linspace(0.05, 0.09, 10))
COLUMN_OFFSET_MM = -15.0


@dataclass(frozen=True)
class SagittalLength:
    """Superior-inferior length (m), the column it was measured on, and hazen's centre."""

    length_m: float
    column_px: int
    centre_xy_px: tuple[int, int]
    lengths_m: tuple[float, ...]  # one per threshold


def rectangle_centre(pixels: np.ndarray) -> tuple[int, int]:
    """hazen ACRObject.find_phantom_center(axial=False): centre of the largest rectangle's
    bounding box, (x, y) rounded half to even."""
    from mrlab.scan.hazen_centre import (
        _require_cv2,  # deferred: import cycle scan.acr.sagittal -> scan -> scan.series -> scan.acr.sagittal
    )

    _require_cv2()
    import cv2  # deferred: optional extra cv2; optional: present once _require_cv2 passed
    img = np.ascontiguousarray(pixels)
    if img.dtype not in (np.uint8, np.uint16, np.int16, np.float32, np.float64):
        img = img.astype(np.float64)
    norm = cv2.normalize(src=img, dst=None, alpha=0, beta=255, norm_type=cv2.NORM_MINMAX, dtype=cv2.CV_8U)
    blur = cv2.GaussianBlur(norm, ksize=(0, 0), sigmaX=1, sigmaY=1, borderType=cv2.BORDER_ISOLATED)
    lo, hi = float(blur.min()), float(blur.max())
    if not hi > lo:
        raise ValueError("image is constant: no phantom outline")
    blur = ((blur - lo) / (hi - lo) * 255).astype(np.uint8)
    contours = cv2.findContours(cv2.Canny(blur, 10, 240), cv2.RETR_TREE, cv2.CHAIN_APPROX_SIMPLE)[0]
    best, best_area = None, 0.0
    for c in contours:
        hull = cv2.convexHull(c)
        approx = cv2.approxPolyDP(hull, 0.1 * cv2.arcLength(hull, True), True)
        area = cv2.contourArea(approx)
        if area > best_area:
            best, best_area = approx, area
    if best is None:
        raise ValueError("no outline found in the localiser")
    x, y, w, h = cv2.boundingRect(best)
    return int(np.round(x + w / 2)), int(np.round(y + h / 2))


def sagittal_length(pixels: np.ndarray, pixel_spacing_mm: tuple[float, float]) -> SagittalLength:
    """hazen's superior-inferior length of the ACR phantom on a sagittal localiser."""
    dx, dy = check_spacing(pixel_spacing_mm)
    cx, cy = rectangle_centre(pixels)
    col = cx + int(np.round(COLUMN_OFFSET_MM / dx))
    if not 0 <= col < np.shape(pixels)[1]:
        raise ValueError(f"the measuring column {col} lies outside the image")
    lengths = []
    for t in THRESHOLDS:
        nz = np.flatnonzero(acr_mask(pixels, t)[:, col])
        if nz.size == 0:
            raise ValueError(f"the mask at {t:.0%} of the maximum misses the measuring column")
        lengths.append((nz[-1] - nz[0]) * dy * 1e-3)
    return SagittalLength(float(np.mean(lengths)), col, (cx, cy), tuple(lengths))
