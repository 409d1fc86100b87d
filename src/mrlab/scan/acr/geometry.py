"""ACR geometric accuracy: phantom lengths on slices 1 and 5, as hazen 2.0.0 measures them.

Slice 1: horizontal and vertical lengths; slice 5: those plus the two diagonals. A length
is (last - first) mask pixel along the row (or column) through the phantom centre, times
the pixel spacing (hazen's `measure_orthogonal_lengths`); a diagonal is the same on the
mask rotated by 45 degrees about the centre (nearest neighbour), times the RMS spacing.
Lengths are whole multiples of the spacing (e.g. 196 x 0.9765625 = 191.40625 mm).
Distortion metrics over the six lengths L (IPEM Report 112): mean(L - 190 mm),
max |L - 190 mm|, and 100 std(L) / mean(L).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mrlab.scan.acr.mask import NOMINAL_DIAMETER_MM, AcrPhantom

_ROT_DEG = 45.0


@dataclass(frozen=True)
class SliceLengths:
    """Lengths measured on one slice (m); diagonals are NaN on slice 1."""

    horizontal_m: float
    vertical_m: float
    diagonal_sw_m: float = math.nan
    diagonal_se_m: float = math.nan
    extents_px: tuple[tuple[int, int], ...] = ()  # (first, last) mask pixel of each line measured

    def values_m(self) -> tuple[float, ...]:
        v = (self.horizontal_m, self.vertical_m, self.diagonal_sw_m, self.diagonal_se_m)
        return tuple(x for x in v if not math.isnan(x))


@dataclass(frozen=True)
class DistortionMetrics:
    """IPEM 112 distortion figures over a set of lengths against the nominal length."""

    mean_error_m: float
    max_abs_error_m: float
    cov_pct: float
    n_lengths: int


def _extent(profile: np.ndarray, what: str) -> tuple[int, int]:
    nz = np.flatnonzero(profile)
    if nz.size == 0:
        raise ValueError(f"the {what} line through the phantom centre misses the phantom mask")
    return int(nz[0]), int(nz[-1])


def orthogonal_extents(mask: np.ndarray, centre_xy: tuple[int, int]) -> tuple[tuple[int, int], tuple[int, int]]:
    """(first, last) mask pixel along the row and along the column through the centre."""
    cx, cy = centre_xy
    rows, cols = mask.shape
    if not (0 <= cy < rows and 0 <= cx < cols):
        raise ValueError(f"centre {centre_xy} (x, y) lies outside the {rows}x{cols} image")
    return _extent(mask[cy, :], "horizontal"), _extent(mask[:, cx], "vertical")


def _rotated_line(mask: np.ndarray, centre_xy: tuple[int, int], horizontal: bool) -> np.ndarray:
    """The row (or column) through the centre of the mask rotated by 45 degrees about the
    centre, nearest neighbour, zero outside (skimage.transform.rotate's inverse map)."""
    cx, cy = centre_xy
    rows, cols = mask.shape
    t = np.arange(cols if horizontal else rows, dtype=np.float64)
    x, y = (t, np.full_like(t, cy)) if horizontal else (np.full_like(t, cx), t)
    th = np.deg2rad(_ROT_DEG)
    c, s = np.cos(th), np.sin(th)
    xi = c * (x - cx) - s * (y - cy) + cx
    yi = s * (x - cx) + c * (y - cy) + cy
    ci = np.sign(xi) * np.floor(np.abs(xi) + 0.5)  # C round(): half away from zero
    ri = np.sign(yi) * np.floor(np.abs(yi) + 0.5)
    inside = (ci >= 0) & (ci < cols) & (ri >= 0) & (ri < rows)
    out = np.zeros(t.size, dtype=bool)
    out[inside] = mask[ri[inside].astype(int), ci[inside].astype(int)]
    return out


def slice_lengths(phantom: AcrPhantom, pixel_spacing_mm: tuple[float, float], diagonals: bool) -> SliceLengths:
    """hazen's lengths on one slice. pixel_spacing_mm is DICOM PixelSpacing; like hazen,
    its first value scales horizontal lengths and its second vertical ones."""
    dx, dy = (float(v) for v in pixel_spacing_mm)
    if not (dx > 0 and dy > 0 and math.isfinite(dx) and math.isfinite(dy)):
        raise ValueError(f"pixel_spacing_mm must be finite and > 0, got {pixel_spacing_mm!r}")
    (h0, h1), (v0, v1) = orthogonal_extents(phantom.mask, phantom.centre_xy)
    h_m, v_m = (h1 - h0) * dx * 1e-3, (v1 - v0) * dy * 1e-3
    if not diagonals:
        return SliceLengths(h_m, v_m, extents_px=((h0, h1), (v0, v1)))
    eff = math.sqrt((dx * dx + dy * dy) / 2)
    se0, se1 = _extent(_rotated_line(phantom.mask, phantom.centre_xy, True), "rotated horizontal")
    sw0, sw1 = _extent(_rotated_line(phantom.mask, phantom.centre_xy, False), "rotated vertical")
    return SliceLengths(h_m, v_m, (sw1 - sw0) * eff * 1e-3, (se1 - se0) * eff * 1e-3,
                        ((h0, h1), (v0, v1), (sw0, sw1), (se0, se1)))


def distortion_metrics(lengths_m: Sequence[float], nominal_m: float = NOMINAL_DIAMETER_MM * 1e-3) -> DistortionMetrics:
    """Mean error, max absolute error (m) and coefficient of variation (%, ddof 0)."""
    L = np.asarray(lengths_m, dtype=np.float64)
    if L.ndim != 1 or L.size == 0 or not np.isfinite(L).all():
        raise ValueError(f"lengths_m must be a non-empty sequence of finite lengths, got {lengths_m!r}")
    if not nominal_m > 0:
        raise ValueError(f"nominal_m must be > 0, got {nominal_m}")
    err = L - nominal_m
    return DistortionMetrics(float(err.mean()), float(np.abs(err).max()), float(100 * L.std() / L.mean()), int(L.size))
