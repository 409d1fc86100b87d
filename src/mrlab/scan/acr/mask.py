"""The ACR phantom's mask and centre, as hazen 2.0.0's ACRObject defines them (pure numpy/scipy).

Mask (`ACRObject.get_mask_image`): pixels above 7 % of the image maximum, bright regions
smaller than 500 px removed (4-connected area opening), then the convex hull of what is
left, with each pixel taken as the diamond of its edge midpoints (skimage's
`convex_hull_image`), so air bubbles and dark inserts count as phantom.
Centre: hazen's OpenCV Hough circle (`mrlab.scan.hazen_centre.acr_centre`); without
OpenCV, the circle fitted (least squares) to the mask's boundary, rounded half to even.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage
from scipy.spatial import ConvexHull, QhullError

MAG_THRESHOLD = 0.07  # fraction of the image maximum (hazen's default)
OPEN_AREA_PX = 500  # regions smaller than this are noise (hazen's default)
NOMINAL_DIAMETER_MM = 190.0  # ACR large phantom, inside diameter
SPACING_RANGE_MM = (0.05, 20.0)  # pixel spacings an MR image of the phantom can have


def check_spacing(pixel_spacing_mm: Iterable[float]) -> tuple[float, float]:
    """(dx, dy) in mm, or ValueError when not finite or outside SPACING_RANGE_MM."""
    try:
        dx, dy = (float(v) for v in pixel_spacing_mm)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"pixel spacing must be two numbers, got {pixel_spacing_mm!r}") from exc
    lo, hi = SPACING_RANGE_MM
    if not (lo <= dx <= hi and lo <= dy <= hi):
        raise ValueError(f"pixel spacing {dx!r} x {dy!r} mm is outside {lo:g}-{hi:g} mm: not an MR image of the "
                         "ACR phantom")
    return dx, dy
_FOUR = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], dtype=bool)


@dataclass(frozen=True)
class AcrPhantom:
    """The phantom found in one slice: whole-pixel centre (x = column, y = row) and mask."""

    centre_x_px: int
    centre_y_px: int
    radius_px: float
    mask: np.ndarray
    fill_fraction: float  # mask area / area of the circle (1 for a disc)
    notes: tuple[str, ...] = ()

    @property
    def centre_xy(self) -> tuple[int, int]:
        return self.centre_x_px, self.centre_y_px


def area_opening(mask: np.ndarray, min_area_px: int = OPEN_AREA_PX) -> NDArray[np.bool_]:
    """Remove 4-connected foreground regions with fewer than `min_area_px` pixels
    (skimage.morphology.area_opening of a binary image)."""
    labelled: tuple[NDArray[np.int32], int] = ndimage.label(mask, structure=_FOUR)  # scipy is untyped
    labels, n = labelled
    if n == 0:
        return np.zeros_like(mask, dtype=bool)
    sizes = np.bincount(labels.ravel())
    keep = sizes >= min_area_px
    keep[0] = False
    return keep[labels]


def convex_hull_mask(mask: np.ndarray, tol: float = 1e-10) -> np.ndarray:
    """Pixels whose centres lie in or on the convex hull of the foreground pixels' edge
    midpoints (skimage.morphology.convex_hull_image with offset coordinates)."""
    m = np.asarray(mask, dtype=bool)
    if not m.any():
        return np.zeros_like(m)
    rows_any = np.flatnonzero(m.any(axis=1))
    # only each row's first and last pixel, and each column's, can be hull vertices
    first_c = np.argmax(m[rows_any], axis=1)
    last_c = m.shape[1] - 1 - np.argmax(m[rows_any, ::-1], axis=1)
    cols_any = np.flatnonzero(m.any(axis=0))
    first_r = np.argmax(m[:, cols_any], axis=0)
    last_r = m.shape[0] - 1 - np.argmax(m[::-1, cols_any], axis=0)
    pts = np.concatenate([np.c_[rows_any, first_c], np.c_[rows_any, last_c],
                          np.c_[first_r, cols_any], np.c_[last_r, cols_any]]).astype(np.float64)
    offsets = np.array([[-0.5, 0], [0.5, 0], [0, -0.5], [0, 0.5]])
    pts = (pts[:, None, :] + offsets[None]).reshape(-1, 2)
    key = (2 * pts[:, 0]).astype(np.int64) * (4 * m.shape[1] + 8) + (2 * pts[:, 1]).astype(np.int64)
    pts = pts[np.unique(key, return_index=True)[1]]  # repeated points can upset Qhull
    try:
        hull = ConvexHull(pts)
    except QhullError:  # a line of pixels: the mask itself
        return m.copy()
    eq = hull.equations  # n_r * r + n_c * c + d <= 0 inside
    r = np.arange(m.shape[0], dtype=np.float64)
    lo = np.full(m.shape[0], -np.inf)
    hi = np.full(m.shape[0], np.inf)
    ok = np.ones(m.shape[0], dtype=bool)
    for nr, nc, d in eq:
        rhs = tol - d - nr * r
        if abs(nc) < 1e-14:
            ok &= rhs >= 0
        elif nc > 0:
            hi = np.minimum(hi, rhs / nc)
        else:
            lo = np.maximum(lo, rhs / nc)
    c0 = np.ceil(lo - 1e-9).clip(0, m.shape[1])
    c1 = np.floor(hi + 1e-9).clip(-1, m.shape[1] - 1)
    out = np.zeros_like(m)
    cols = np.arange(m.shape[1])
    valid = ok & (c1 >= c0)
    out[valid] = (cols[None, :] >= c0[valid, None]) & (cols[None, :] <= c1[valid, None])
    return out


def acr_mask(image: np.ndarray, mag_threshold: float = MAG_THRESHOLD,
             open_area_px: int = OPEN_AREA_PX) -> np.ndarray:
    """hazen's phantom mask: > mag_threshold x max, area opening, convex hull."""
    img = _image(image)
    if not 0 < mag_threshold < 1:
        raise ValueError(f"mag_threshold must be in (0, 1), got {mag_threshold}")
    top = float(img.max())
    if not top > 0:
        raise ValueError("image: no positive pixel, no phantom")
    opened = area_opening(img > mag_threshold * top, open_area_px)
    if not opened.any():
        raise ValueError(f"image: no bright region of {open_area_px} px or more above "
                         f"{mag_threshold:.0%} of the maximum, no phantom")
    return convex_hull_mask(opened)


def fit_circle(points_rc: np.ndarray) -> tuple[float, float, float]:
    """Least-squares (Kasa) circle through (row, col) points: (row, col, radius)."""
    p = np.asarray(points_rc, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3:
        raise ValueError("points_rc must have shape (n, 2) with n >= 3")
    a = np.c_[2 * p, np.ones(len(p))]
    b = (p ** 2).sum(axis=1)
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    r0, c0 = sol[0], sol[1]
    rad2 = sol[2] + r0 ** 2 + c0 ** 2
    if not rad2 > 0:
        raise ValueError("points do not lie on a circle")
    return float(r0), float(c0), math.sqrt(rad2)


def find_acr_phantom(image: np.ndarray, pixel_spacing_mm: tuple[float, float],
                     mag_threshold: float = MAG_THRESHOLD) -> AcrPhantom:
    """Mask and whole-pixel centre of the (round, axial) ACR phantom in one slice.

    The centre is hazen's (OpenCV Hough circle) when OpenCV is installed, else the circle
    fitted to the mask boundary; `notes` say which, and when hazen would have switched to
    local thresholding (strong intensity variation inside the phantom), which is not done.
    """
    from mrlab.scan.hazen_centre import (  # deferred: import cycle scan.acr.mask -> scan -> scan.series -> scan.acr.mask
        HAVE_CV2,
        NO_CV2_NOTE,
        acr_centre,
    )

    dx, dy = check_spacing(pixel_spacing_mm)
    mask = acr_mask(image, mag_threshold)
    notes = []
    if HAVE_CV2:
        cx, cy, rad = acr_centre(image, dx, dy)
    else:
        edge = mask & ~ndimage.binary_erosion(mask, structure=_FOUR, border_value=0)
        r0, c0, rad = fit_circle(np.argwhere(edge))
        cx, cy = int(np.round(c0)), int(np.round(r0))
        notes.append(NO_CV2_NOTE)
    img = np.asarray(image, dtype=np.float64)
    yy, xx = np.ogrid[1:img.shape[0] + 1, 1:img.shape[1] + 1]  # hazen's 1-based grid
    vals = img[((xx - cx) ** 2 + (yy - cy) ** 2 <= (80 // dx) ** 2) & (img != 0)]
    if vals.size and np.percentile(vals, 80) - np.percentile(vals, 10) > 0.9 * img.max():
        notes.append("large intensity variation inside the phantom: hazen switches to local (Sauvola) "
                     "thresholding here, this analysis keeps the global 7 % threshold")
    fill = float(mask.sum() / (math.pi * rad ** 2)) if rad > 0 else math.nan
    return AcrPhantom(cx, cy, float(rad), mask, fill, tuple(notes))


def _image(image: np.ndarray) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim != 2 or min(img.shape) < 16:
        raise ValueError(f"image must be 2-D and at least 16x16 px, got shape {img.shape}")
    img = img.astype(np.float64)
    if not np.isfinite(img).all():
        raise ValueError("image contains NaN or infinite pixels")
    return img
