"""Find a uniform phantom in an MR image and place the SNR ROIs on it (pure numpy/scipy).

The conventions follow hazen 2.0.0's MagNET SNR task so that results can be compared
with it: Gaussian blur (5x5, sigma 1.1), Li's minimum cross-entropy threshold started at
the median, the largest connected component, then the centre of its minimum enclosing
circle (transverse images of the cylinder) or of its minimum-area rectangle (sagittal or
coronal images), truncated to whole pixels. ROIs are five 20x20 px squares: one at the
centre and four with centres at (+-40, +-40) px.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage
from scipy.spatial import ConvexHull, QhullError

PhantomShape = Literal["circle", "rectangle"]

# cv2.GaussianBlur with a 5x5 kernel and sigma 0 uses sigma = 0.3*((5-1)/2 - 1) + 0.8.
_BLUR_SIGMA_PX = 1.1
_BLUR_RADIUS_PX = 2

HAZEN_ROI_SIZE_PX = 20
HAZEN_ROI_OFFSETS_PX: tuple[tuple[int, int], ...] = (
    (0, 0),
    (-40, -40),
    (40, -40),
    (-40, 40),
    (40, 40),
)  # (row, col) offsets of the ROI centres from the phantom centre


@dataclass(frozen=True)
class Roi:
    """A rectangular region of interest: top-left corner and size, in pixels."""

    row0: int
    col0: int
    height: int
    width: int

    @classmethod
    def centred(cls, row: int, col: int, size_px: int) -> Roi:
        half = size_px // 2
        return cls(row - half, col - half, size_px, size_px)

    def within(self, shape: tuple[int, ...]) -> bool:
        rows, cols = shape[-2], shape[-1]
        return (
            self.row0 >= 0
            and self.col0 >= 0
            and self.row0 + self.height <= rows
            and self.col0 + self.width <= cols
            and self.height > 1
            and self.width > 1
        )

    def take(self, image: np.ndarray) -> np.ndarray:
        """The pixels of `image` (..., rows, cols) inside this ROI."""
        return image[..., self.row0 : self.row0 + self.height, self.col0 : self.col0 + self.width]


@dataclass(frozen=True)
class Phantom:
    """The detected phantom: sub-pixel centre of its hull, hazen's whole-pixel centre, mask."""

    centre_row: float
    centre_col: float
    shape: PhantomShape
    mask: np.ndarray
    threshold: float
    how: str = ""  # how hazen's centre was found (its shape, its fallback) or "numpy hull"
    hazen_centre: tuple[int, int] | None = None  # (row, col) as hazen finds it (OpenCV)

    @property
    def centre_px(self) -> tuple[int, int]:
        """(row, col) in whole pixels where the SNR ROIs go: hazen's own centre (OpenCV),
        else the hull centre truncated as hazen truncates (int())."""
        if self.hazen_centre is not None:
            return self.hazen_centre
        return int(self.centre_row), int(self.centre_col)


def shape_for_orientation(orientation: str) -> PhantomShape:
    """The MagNET cylinder is a circle in transverse images, a rectangle otherwise."""
    o = orientation.lower()
    if o in ("transverse", "axial"):
        return "circle"
    if o in ("sagittal", "coronal"):
        return "rectangle"
    raise ValueError(f"orientation must be transverse, sagittal or coronal, got {orientation!r}")


def li_threshold(values: np.ndarray, initial: float | None = None,
                 initial_quantile: float | None = None) -> float:
    """Li's iterative minimum cross-entropy threshold (as skimage.filters.threshold_li).

    The start is `initial`, else the `initial_quantile` of the values, else their mean.
    One sort serves the tolerance (half the smallest gap between distinct values), the
    quantile and, through cumulative sums, every iteration's class means in O(log n).
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    v = np.sort(v[np.isfinite(v)])
    if v.size == 0:
        raise ValueError("values: no finite pixels to threshold")
    gaps = np.diff(v)
    gaps = gaps[gaps > 0]
    if gaps.size == 0:
        raise ValueError("values: image is constant, no phantom to find")
    vmin = v[0]
    v = v - vmin
    tol = float(gaps.min()) / 2
    csum = np.cumsum(v)
    total, n = csum[-1], v.size
    if initial is not None:
        t_next = float(initial) - vmin
    elif initial_quantile is not None:
        if not 0 <= initial_quantile <= 1:
            raise ValueError(f"initial_quantile must be in [0, 1], got {initial_quantile}")
        pos = initial_quantile * (n - 1)  # numpy's default (linear) quantile
        lo = int(np.floor(pos))
        hi = min(lo + 1, n - 1)
        t_next = float(v[lo] + (pos - lo) * (v[hi] - v[lo]))
    else:
        t_next = float(total / n)
    t_curr = -2 * tol
    for _ in range(1000):
        if abs(t_next - t_curr) <= tol:
            break
        t_curr = t_next
        k = int(np.searchsorted(v, t_curr, side="right"))  # v[:k] <= t: background
        if k == 0 or k == n:
            break
        mean_back = csum[k - 1] / k
        mean_fore = (total - csum[k - 1]) / (n - k)
        if mean_back == 0:
            break
        t_next = (mean_back - mean_fore) / (np.log(mean_back) - np.log(mean_fore))
    return float(t_next + vmin)


def phantom_mask(image: np.ndarray) -> tuple[np.ndarray, float]:
    """Largest bright connected region after blur and Li threshold; returns (mask, threshold)."""
    img = _as_image(image, "image")
    blurred = ndimage.gaussian_filter(
        img, _BLUR_SIGMA_PX, mode="mirror", truncate=_BLUR_RADIUS_PX / _BLUR_SIGMA_PX
    )
    if np.issubdtype(np.asarray(image).dtype, np.integer):
        blurred = np.rint(blurred)  # cv2 blurs integer images into the same integer type
    thr = li_threshold(blurred, initial_quantile=0.5)  # hazen starts Li at the median
    fore = blurred > thr
    labels, n = ndimage.label(fore)
    if n == 0:
        raise ValueError("image: no pixel above the phantom threshold")
    sizes = np.bincount(labels.ravel())[1:]
    mask = labels == (int(np.argmax(sizes)) + 1)
    if mask.sum() < 16:
        raise ValueError("image: the brightest region is too small to be a phantom")
    return mask, thr


def find_phantom(image: np.ndarray, shape: PhantomShape) -> Phantom:
    """Locate the phantom and its centre as hazen's SNR task does (OpenCV shape detection,
    `mrlab.scan.hazen_centre.magnet_centre`); without OpenCV, the centre of the minimum
    enclosing circle or minimum-area rectangle of the largest region's hull."""
    if shape not in ("circle", "rectangle"):
        raise ValueError(f"shape must be 'circle' or 'rectangle', got {shape!r}")
    mask, thr = phantom_mask(image)
    from mrlab.scan.hazen_centre import (  # deferred: import cycle scan.phantom -> scan.hazen_centre -> scan.phantom
        HAVE_CV2,
        magnet_centre,
    )

    edge = mask & ~erode(mask, 1)
    pts = np.argwhere(edge).astype(np.float64)[:, ::-1]  # (x=col, y=row)
    try:
        hull = pts[ConvexHull(pts).vertices]
    except QhullError as exc:  # all boundary points on a line
        raise ValueError("image: the phantom region is degenerate (a line)") from exc
    if shape == "circle":
        (cx, cy), _ = min_enclosing_circle(hull)
    else:
        (cx, cy), _, _ = min_area_rectangle(hull)
    if HAVE_CV2:
        col, row, how = magnet_centre(image, "transverse" if shape == "circle" else "sagittal")
        return Phantom(cy, cx, shape, mask, thr, how=how, hazen_centre=(row, col))
    return Phantom(cy, cx, shape, mask, thr, how="numpy hull (OpenCV not installed)")


def min_enclosing_circle(points: np.ndarray) -> tuple[tuple[float, float], float]:
    """Smallest circle holding all (x, y) points (Welzl's incremental algorithm)."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) == 0:
        raise ValueError("points must have shape (n, 2) with n >= 1")
    p = p[np.random.default_rng(0).permutation(len(p))]
    eps = 1e-9
    c, r = p[0], 0.0
    for i in range(1, len(p)):
        if np.hypot(*(p[i] - c)) <= r + eps:
            continue
        c, r = p[i], 0.0
        for j in range(i):
            if np.hypot(*(p[j] - c)) <= r + eps:
                continue
            c = (p[i] + p[j]) / 2
            r = float(np.hypot(*(p[i] - c)))
            for k in range(j):
                if np.hypot(*(p[k] - c)) <= r + eps:
                    continue
                c, r = _circumcircle(p[i], p[j], p[k])
    return (float(c[0]), float(c[1])), float(r)


def _circumcircle(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, float]:
    d = 2 * (a[0] * (b[1] - c[1]) + b[0] * (c[1] - a[1]) + c[0] * (a[1] - b[1]))
    if abs(d) < 1e-12:  # collinear: the circle on the farthest pair
        pairs = [(a, b), (a, c), (b, c)]
        u, v = max(pairs, key=lambda uv: np.hypot(*(uv[0] - uv[1])))
        centre = (u + v) / 2
        return centre, float(np.hypot(*(u - centre)))
    sa, sb, sc = a @ a, b @ b, c @ c
    ux = (sa * (b[1] - c[1]) + sb * (c[1] - a[1]) + sc * (a[1] - b[1])) / d
    uy = (sa * (c[0] - b[0]) + sb * (a[0] - c[0]) + sc * (b[0] - a[0])) / d
    centre = np.array([ux, uy])
    return centre, float(np.hypot(*(a - centre)))


def min_area_rectangle(hull: np.ndarray) -> tuple[tuple[float, float], tuple[float, float], float]:
    """Minimum-area bounding rectangle of convex-hull points (rotating calipers over edges).

    Returns ((cx, cy), (width, height), angle_rad).
    """
    h = np.asarray(hull, dtype=np.float64)
    if h.ndim != 2 or h.shape[1] != 2 or len(h) < 3:
        raise ValueError("hull must have shape (n, 2) with n >= 3")
    edges = np.roll(h, -1, axis=0) - h
    angles = np.unique(np.mod(np.arctan2(edges[:, 1], edges[:, 0]), np.pi / 2))
    cos, sin = np.cos(angles), np.sin(angles)
    # rotate every point by -angle: u along the edge, v across it
    u = h[:, 0][None, :] * cos[:, None] + h[:, 1][None, :] * sin[:, None]
    v = -h[:, 0][None, :] * sin[:, None] + h[:, 1][None, :] * cos[:, None]
    umin, umax, vmin, vmax = u.min(1), u.max(1), v.min(1), v.max(1)
    area = (umax - umin) * (vmax - vmin)
    i = int(np.argmin(area))
    uc, vc = (umin[i] + umax[i]) / 2, (vmin[i] + vmax[i]) / 2
    cx = uc * cos[i] - vc * sin[i]
    cy = uc * sin[i] + vc * cos[i]
    return (float(cx), float(cy)), (float(umax[i] - umin[i]), float(vmax[i] - vmin[i])), float(angles[i])


def hazen_rois(centre_px: tuple[int, int], size_px: int = HAZEN_ROI_SIZE_PX,
               offsets_px: Sequence[tuple[int, int]] = HAZEN_ROI_OFFSETS_PX) -> list[Roi]:
    """The five SNR ROIs around a (row, col) centre: centre plus four at +-40 px diagonals."""
    r, c = centre_px
    return [Roi.centred(r + dr, c + dc, size_px) for dr, dc in offsets_px]


def background_rois(shape: tuple[int, int], mask: np.ndarray, size_px: int = 20,
                    margin_px: int = 5, clearance_px: int = 10) -> list[Roi]:
    """Corner ROIs in air for the single-image method, clear of the (dilated) phantom."""
    rows, cols = shape
    far = dilate(mask, clearance_px)
    candidates = [
        Roi(margin_px, margin_px, size_px, size_px),
        Roi(margin_px, cols - margin_px - size_px, size_px, size_px),
        Roi(rows - margin_px - size_px, margin_px, size_px, size_px),
        Roi(rows - margin_px - size_px, cols - margin_px - size_px, size_px, size_px),
    ]
    return [roi for roi in candidates if roi.within(shape) and not roi.take(far).any()]


def dilate(mask: np.ndarray, radius_px: int) -> NDArray[np.bool_]:
    """Dilation by a (2r+1)-px square: separable max filters, O(1) per pixel in r."""
    grown: NDArray[np.uint8] = ndimage.maximum_filter(mask.astype(np.uint8), size=2 * radius_px + 1, mode="constant",
                                                      cval=0)  # scipy is untyped
    return grown > 0


def erode(mask: np.ndarray, radius_px: int) -> NDArray[np.bool_]:
    """Erosion by a (2r+1)-px square; outside the image counts as background."""
    shrunk: NDArray[np.uint8] = ndimage.minimum_filter(mask.astype(np.uint8), size=2 * radius_px + 1,
                                                       mode="constant", cval=0)
    return shrunk > 0


def _as_image(image: np.ndarray, name: str) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim != 2:
        raise ValueError(f"{name} must be 2-D (rows, cols), got shape {img.shape}")
    if img.shape[0] < 8 or img.shape[1] < 8:
        raise ValueError(f"{name} is too small ({img.shape}) to hold a phantom")
    img = img.astype(np.float64)
    if not np.isfinite(img).all():
        raise ValueError(f"{name} contains NaN or infinite pixels")
    return img
