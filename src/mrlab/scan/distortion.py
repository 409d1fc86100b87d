"""Geometric distortion of a phantom image: length along each in-plane axis vs a reference.

Pure numpy. The measurement is hazen's ACR geometric accuracy (`mrlab.scan.acr.geometry`):
the phantom is hazen's mask (above 7 % of the maximum, small regions removed, convex
hull) and its lengths are taken along the row and the column through hazen's whole-pixel
phantom centre. hazen counts whole pixels (`hazen_length_m`, as it reports them); on the
same two lines the edges are also located to sub-pixel at the half level between air and
the phantom plateau (`extent_m`), because one pixel is 0.5 % of a 190 mm phantom while M3
limits are 0.2 %. M3 compares `extent_m` of a robot scan with the baseline's.
Distortion is 100 x (measured - reference) / reference along each axis. Axes are named by
the patient direction they run along: LR (x), AP (y), SI (z).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from mrlab.scan.acr.geometry import orthogonal_extents
from mrlab.scan.acr.mask import acr_mask
from mrlab.scan.phantom import Phantom, dilate, erode

PATIENT_AXES = ("LR", "AP", "SI")


@dataclass(frozen=True)
class PhantomGeometry:
    """Measured extents (m) of the phantom along the image's two in-plane patient axes."""

    extent_m: dict[str, float]  # sub-pixel length, e.g. {"AP": 0.19, "SI": 0.19} for a sagittal image
    horizontal_axis: str  # patient axis along image columns (increasing column index)
    vertical_axis: str  # patient axis along image rows (increasing row index)
    edges_px: dict[str, tuple[float, float]]  # sub-pixel edge positions per axis
    hazen_length_m: dict[str, float] = field(default_factory=dict)  # hazen's whole-pixel lengths
    centre_px: tuple[int, int] | None = None  # (row, col) the lines run through


def axis_names(orientation_cosines: Sequence[float]) -> tuple[str, str]:
    """(horizontal, vertical) patient axes from DICOM ImageOrientationPatient (6 cosines)."""
    c = np.asarray(orientation_cosines, dtype=np.float64)
    if c.shape != (6,) or not np.isfinite(c).all():
        raise ValueError(f"orientation_cosines must be 6 finite numbers, got {orientation_cosines!r}")
    row_dir, col_dir = c[:3], c[3:]
    h, v = int(np.argmax(np.abs(row_dir))), int(np.argmax(np.abs(col_dir)))
    if h == v:
        raise ValueError(f"orientation_cosines {orientation_cosines!r}: row and column directions "
                         "run along the same patient axis")
    return PATIENT_AXES[h], PATIENT_AXES[v]


def edge_positions(profile: np.ndarray, level: float) -> tuple[float, float]:
    """First and last sub-pixel positions where `profile` crosses `level` from outside."""
    p = np.asarray(profile, dtype=np.float64)
    above = p >= level
    if not above.any():
        raise ValueError("profile never reaches the edge level: no phantom on this line")
    i, j = int(np.argmax(above)), int(len(p) - 1 - np.argmax(above[::-1]))
    if i == 0 or j == len(p) - 1:
        raise ValueError("the phantom reaches the edge of the image: its extent cannot be measured")
    left = (i - 1) + (level - p[i - 1]) / (p[i] - p[i - 1])
    right = j + (p[j] - level) / (p[j] - p[j + 1])
    return float(left), float(right)


def edges_near(profile: np.ndarray, level: float, ends_px: tuple[int, int], window_px: int = 3) -> tuple[float, float]:
    """Sub-pixel crossings of `level` nearest outside the mask's first and last pixel
    (within window_px); where the profile does not cross there (a notch or an insert on
    the line), the mask's own boundary, half a pixel outside its end pixel."""
    p = np.asarray(profile, dtype=np.float64)
    a, b = ends_px
    left, right = a - 0.5, b + 0.5
    for i in range(max(a - window_px, 1), min(a + window_px, len(p) - 1) + 1):
        if p[i - 1] < level <= p[i]:
            left = (i - 1) + (level - p[i - 1]) / (p[i] - p[i - 1])
            break
    for j in range(min(b + window_px, len(p) - 2), max(b - window_px, 0) - 1, -1):
        if p[j + 1] < level <= p[j]:
            right = j + (p[j] - level) / (p[j] - p[j + 1])
            break
    return float(left), float(right)


def measure_geometry(image: np.ndarray, phantom: Phantom, pixel_spacing_m: tuple[float, float],
                     orientation_cosines: Sequence[float], band_px: int = 2,
                     level: float = 0.5) -> PhantomGeometry:
    """Phantom length along both image axes through hazen's centre, in metres.

    pixel_spacing_m is DICOM order (between rows, between columns); band_px rows/columns
    either side of the centre line are averaged for the sub-pixel edges to damp noise (a
    5 px band changes a 190 mm chord of a circle by < 0.01 %).
    """
    img = np.asarray(image, dtype=np.float64)
    if img.ndim != 2 or img.shape != phantom.mask.shape:
        raise ValueError(f"image must be 2-D with the phantom mask's shape {phantom.mask.shape}, got {img.shape}")
    dr, dc = (float(x) for x in pixel_spacing_m)
    if not (dr > 0 and dc > 0):
        raise ValueError(f"pixel_spacing_m must be > 0, got {pixel_spacing_m!r}")
    if not (isinstance(band_px, int) and band_px >= 0):
        raise ValueError(f"band_px must be an int >= 0, got {band_px!r}")
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level}")
    horizontal, vertical = axis_names(orientation_cosines)
    mask = acr_mask(image)
    r, c = phantom.centre_px
    (h0, h1), (v0, v1) = orthogonal_extents(mask, (c, r))
    if h0 == 0 or v0 == 0 or h1 == img.shape[1] - 1 or v1 == img.shape[0] - 1:
        raise ValueError("the phantom reaches the edge of the image: its extent cannot be measured")
    inner = erode(mask, 5)
    outer = dilate(mask, 5)
    if not inner.any() or outer.all():
        raise ValueError("the phantom mask is too small or fills the image: no plateau or no air")
    plateau, air = float(np.median(img[inner])), float(np.median(img[~outer]))
    thr = air + level * (plateau - air)
    r0, r1 = max(r - band_px, 0), min(r + band_px + 1, img.shape[0])
    c0, c1 = max(c - band_px, 0), min(c + band_px + 1, img.shape[1])
    h_edges = edges_near(img[r0:r1, :].mean(axis=0), thr, (h0, h1))
    v_edges = edges_near(img[:, c0:c1].mean(axis=1), thr, (v0, v1))
    return PhantomGeometry(
        extent_m={horizontal: (h_edges[1] - h_edges[0]) * dc, vertical: (v_edges[1] - v_edges[0]) * dr},
        horizontal_axis=horizontal, vertical_axis=vertical,
        edges_px={horizontal: h_edges, vertical: v_edges},
        hazen_length_m={horizontal: (h1 - h0) * dc, vertical: (v1 - v0) * dr}, centre_px=(r, c),
    )


def distortion_pct(measured: PhantomGeometry, reference: PhantomGeometry | Mapping[str, float]) -> dict[str, float]:
    """100 x (measured - reference) / reference for each axis both share (signed, %)."""
    ref = reference.extent_m if isinstance(reference, PhantomGeometry) else dict(reference)
    common = [a for a in measured.extent_m if a in ref]
    if not common:
        raise ValueError(f"reference axes {sorted(ref)} share none with the measured axes "
                         f"{sorted(measured.extent_m)} (different image planes?)")
    out = {}
    for a in common:
        if not (ref[a] > 0 and math.isfinite(ref[a])):
            raise ValueError(f"reference extent along {a} must be finite and > 0, got {ref[a]!r}")
        out[a] = 100.0 * (measured.extent_m[a] - ref[a]) / ref[a]
    return out
