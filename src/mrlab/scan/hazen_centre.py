"""Phantom centres exactly as hazen 2.0.0 finds them, with OpenCV (pure: arrays in, numbers out).

hazen's SNR ROIs, ACR lengths, uniformity and ghosting all hang on a whole-pixel phantom
centre that OpenCV computes: `ShapeDetector` (Gaussian blur, Li threshold, contours,
minimum enclosing circle or minimum-area rectangle) for the MagNET SNR task, and a Hough
circle transform of the Laplacian of the box-blurred image for the ACR tasks. A centre
one pixel off moves SNR by up to 1.5 % and an ACR diagonal by one pixel, so OpenCV is
called the way hazen calls it. `HAVE_CV2` is False when OpenCV is not installed; callers
then fall back to their numpy estimates and say so in their notes.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import ParamSpec, TypeVar

import numpy as np
from scipy import ndimage

from mrlab.scan.phantom import li_threshold

try:  # optional at import time: the numpy estimates stand in without it
    import cv2
except ImportError:  # pragma: no cover - exercised where OpenCV is absent
    CV2_INSTALLED = False
else:
    CV2_INSTALLED = True

HAVE_CV2 = CV2_INSTALLED  # the callers' switch: tests and `agreement` turn it off for the numpy estimates
NO_CV2_NOTE = "OpenCV is not installed: phantom centre from the numpy estimate, which can differ from hazen's by 1 px"


class ShapeNotFound(ValueError):
    """hazen's shape detection found no (or more than one) phantom outline."""


def _require_cv2() -> None:
    if not CV2_INSTALLED:
        raise RuntimeError(NO_CV2_NOTE)


def cv2_errors() -> tuple[type[BaseException], ...]:
    """What OpenCV raises on input it cannot process (mapped to ValueError by callers)."""
    return (cv2.error,) if CV2_INSTALLED else ()


def _shapes(pixels: np.ndarray) -> dict[str, list[np.ndarray]]:
    """hazen's ShapeDetector.find_contours + detect: contours of the Li-thresholded
    Gaussian-blurred image, grouped by the vertex count of their polygon approximation."""
    blurred = cv2.GaussianBlur(np.ascontiguousarray(pixels).copy(), (5, 5), 0)
    thr = li_threshold(blurred, initial=float(np.quantile(blurred, 0.50)))
    thresh = np.where(blurred > thr, 255, 0).astype(np.uint8)
    found = cv2.findContours(thresh, cv2.RETR_TREE, cv2.CHAIN_APPROX_NONE)
    contours = found[0] if len(found) == 2 else found[1]
    shapes: dict[str, list[np.ndarray]] = {}
    for c in contours:
        peri = cv2.arcLength(c, True)
        if peri < 100:
            continue
        n = len(cv2.approxPolyDP(c, 0.04 * peri, True))
        shape = {3: "triangle", 4: "rectangle", 5: "pentagon"}.get(n, "circle")
        shapes.setdefault(shape, []).append(c)
    return shapes


_P = ParamSpec("_P")
_R = TypeVar("_R")


def _as_value_errors(fn: Callable[_P, _R]) -> Callable[_P, _R]:
    """OpenCV's errors on input it cannot process become ValueErrors naming the step."""

    @functools.wraps(fn)
    def wrapped(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        try:
            return fn(*args, **kwargs)
        except cv2.error as exc:
            raise ValueError(f"OpenCV cannot process the image ({fn.__name__}): {str(exc).strip()[-200:]}") from exc
    return wrapped


def magnet_centre(pixels: np.ndarray, orientation: str) -> tuple[int, int, str]:
    """hazen SNR task's `get_object_centre`: (col, row, how) in whole pixels.

    Transverse: the one circle (the largest when several); sagittal/coronal: the one
    rectangle; otherwise, or when that fails, the centroid of the first Li-thresholded
    region, truncated (`how` says which path was taken).
    """
    _require_cv2()
    arr = np.asarray(pixels)
    o = orientation.lower()
    try:
        shapes = _shapes(arr)
        if o in ("sagittal", "coronal"):
            rects = shapes.get("rectangle", [])
            if len(rects) != 1:
                raise ShapeNotFound(f"{len(rects)} rectangles")
            (col, row), _, _ = cv2.minAreaRect(rects[0])
            return int(col), int(row), "rectangle"
        if o in ("transverse", "axial"):
            circles = shapes.get("circle", [])
            if not circles:
                raise ShapeNotFound("no circle")
            best = max(circles, key=lambda c: cv2.minEnclosingCircle(c)[1])
            (col, row), _ = cv2.minEnclosingCircle(best)
            return int(col), int(row), "circle" if len(circles) == 1 else "largest circle"
        raise ShapeNotFound(f"orientation {orientation!r}")
    except ShapeNotFound as exc:
        a = arr.astype(np.int64)
        mask = a > li_threshold(a)
        labels, n = ndimage.label(mask, structure=np.ones((3, 3), dtype=bool))
        if n == 0:
            raise ValueError("image: no pixel above the Li threshold, no phantom") from exc
        r, c = ndimage.center_of_mass(labels == 1)  # the first region in raster order, as regionprops
        return int(c), int(r), f"Li-threshold centroid (shape detection: {exc})"


def acr_centre(pixels: np.ndarray, dx_mm: float, dy_mm: float) -> tuple[int, int, float]:
    """hazen ACRObject.find_phantom_center (axial): Hough circle of the Laplacian of the
    5x5 box-blurred image; (x, y) rounded half to even, and the radius (px)."""
    _require_cv2()
    if not (dx_mm > 0 and dy_mm > 0 and math.isfinite(dx_mm) and math.isfinite(dy_mm)):
        raise ValueError(f"pixel spacing must be finite and > 0, got {dx_mm!r}, {dy_mm!r}")
    img = np.ascontiguousarray(pixels)
    if img.dtype not in (np.uint8, np.uint16, np.int16, np.float32, np.float64):
        img = img.astype(np.float64)
    grad = cv2.Laplacian(cv2.blur(img, (5, 5)), cv2.CV_64F)
    grad8 = cv2.normalize(src=grad, dst=None, alpha=0, beta=255, norm_type=cv2.NORM_MINMAX, dtype=cv2.CV_8U)
    min_dist, r_min, r_max = int(180 / dy_mm), int(180 / (2 * dy_mm)), int(200 / (2 * dx_mm))
    found = cv2.HoughCircles(grad8, cv2.HOUGH_GRADIENT_ALT, 1, param1=300, param2=0.9, minDist=min_dist,
                             minRadius=r_min, maxRadius=r_max)
    if found is None:
        found = cv2.HoughCircles(grad8, cv2.HOUGH_GRADIENT, 1, param1=50, param2=30, minDist=min_dist,
                                 minRadius=r_min, maxRadius=r_max)
    if found is None:
        raise ValueError("no circle of the ACR phantom's size (radius 90-100 mm) found in the image")
    x, y, r = (float(v) for v in np.asarray(found).reshape(-1)[:3])
    return int(np.round(x)), int(np.round(y)), float(np.round(r))


def has_small_circle(pixels: np.ndarray, dx_mm: float) -> bool:
    """hazen utils.detect_circle: does a 5-16 mm circle (ACR slice 1's ring) show up?
    hazen puts the slice with it first when only one end slice has one."""
    _require_cv2()
    img = np.ascontiguousarray(pixels)
    if img.dtype not in (np.uint8, np.uint16, np.int16, np.float32, np.float64):
        img = img.astype(np.float64)
    norm = cv2.normalize(src=img, dst=None, alpha=0, beta=255, norm_type=cv2.NORM_MINMAX, dtype=cv2.CV_8U)
    found = cv2.HoughCircles(norm, cv2.HOUGH_GRADIENT_ALT, 1, param1=300, param2=0.9, minDist=int(10 / dx_mm),
                             minRadius=int(5 / (2 * dx_mm)), maxRadius=int(16 / (2 * dx_mm)))
    if found is None:
        found = cv2.HoughCircles(norm, cv2.HOUGH_GRADIENT, 1, param1=50, param2=30, minDist=int(10 / dx_mm),
                                 minRadius=int(5 / dx_mm), maxRadius=int(16 / dx_mm))
    return found is not None


if CV2_INSTALLED:
    magnet_centre = _as_value_errors(magnet_centre)
    acr_centre = _as_value_errors(acr_centre)
    has_small_circle = _as_value_errors(has_small_circle)
