"""ACR percent signal ghosting (PSG) on slice 7, as hazen 2.0.0 computes it (pure).

A ~160 mm circular ROI in the phantom (centre shifted 5 mm down) and four elliptical ROIs
(~10 cm^2, 4:1) in the air left, right, above and below it, each centred between the
phantom's edge and the image's and squeezed when it would not fit; PSG = 100 x
|(top + bottom) - (left + right)| / (2 x central mean). The grid is hazen's 1-based one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Ghosting:
    """PSG (%) and the mean of each ROI (stored pixel values)."""

    psg_pct: float
    central_mean: float
    top_mean: float
    bottom_mean: float
    left_mean: float
    right_mean: float
    centre_xy_px: tuple[int, int]


def _squeeze(near: float, far: float, sad: float, point: int) -> float:
    """hazen's factor for the left and top ellipses: 1, or the ratio that squeezes the
    ellipse between the image edge (0) and the phantom's first pixel (`point`)."""
    if near < 0 or far > point:
        return _factor(max([near, far - point], key=abs), sad)
    return 1.0


def _factor(d: float, sad: float) -> float:
    room = sad / 2 - abs(d)
    if not room > 0:
        raise ValueError("a ghosting ROI does not fit between the phantom and the edge of the field of view "
                         "(hazen gives NaN here)")
    return (sad / 2) / room


def signal_ghosting(image: np.ndarray, mask: np.ndarray, centre_xy_px: tuple[int, int],
                    pixel_spacing_mm: tuple[float, float]) -> Ghosting:
    """PSG of one slice from its ACR phantom mask and centre (x = column, y = row)."""
    img = np.asarray(image, dtype=np.float64)
    m = np.asarray(mask, dtype=bool)
    if img.ndim != 2 or img.shape != m.shape:
        raise ValueError(f"image {img.shape} and mask {m.shape} must be the same 2-D shape")
    if img.shape[0] != img.shape[1]:
        raise ValueError(f"hazen's ghosting ROIs assume a square matrix, got {img.shape[0]}x{img.shape[1]}")
    dx, dy = (float(v) for v in pixel_spacing_mm)
    cx, cy = centre_xy_px
    n = img.shape[0]
    grid = np.linspace(1, n, n)
    x, y = np.meshgrid(grid, grid)
    r_large = math.ceil(80 / dx)
    lroi = (x - cx) ** 2 + (y - cy - 5 / dy) ** 2 <= r_large ** 2
    sad = 2 * math.ceil(math.sqrt(1000 / (4 * math.pi)) / dx)
    r2 = (10 / dx) ** 2
    cols = np.flatnonzero(m.sum(axis=0) > 0)
    rows = np.flatnonzero(m.sum(axis=1) > 0)
    if cols.size == 0:
        raise ValueError("empty phantom mask")
    w_point, e_point, n_point, s_point = int(cols[0]), int(cols[-1]), int(rows[0]), int(rows[-1])
    w_c = math.floor(w_point / 2)
    f_w = _squeeze(w_c - sad / 2 - 5, w_c + sad / 2 + 5, sad, w_point)
    w_roi = ((y - cy) / (4 * f_w)) ** 2 + ((x - w_c) * f_w) ** 2 <= r2
    e_c = e_point + math.ceil((n - e_point) / 2)
    f_e = 1.0
    if e_c + sad / 2 + 5 > n - 1 or e_c - sad / 2 - 5 < e_point:
        f_e = _factor(max([n - 1 - (e_c + sad / 2 + 5), (e_c - sad / 2 - 5) - e_point], key=abs), sad)
    e_roi = ((y - cy) / (4 * f_e)) ** 2 + ((x - e_c) * f_e) ** 2 <= r2
    n_c = float(np.round(n_point / 2))
    f_n = _squeeze(n_c - sad / 2 - 5, n_c + sad / 2 + 5, sad, n_point)
    n_roi = ((y - n_c) * f_n) ** 2 + ((x - cx) / (4 * f_n)) ** 2 <= r2
    s_c = s_point + float(np.round((n - s_point) / 2))
    f_s = 1.0
    if s_c + sad / 2 + 5 > n - 1 or s_c - sad / 2 - 5 < s_point:
        f_s = _factor(max([n - 1 - (s_c + sad / 2 + 5), (s_c - sad / 2 - 5) - s_point], key=abs), sad)
    s_roi = ((y - s_c) * f_s) ** 2 + ((x - cx) / (4 * f_s)) ** 2 <= r2
    means = {}
    for name, roi in (("central", lroi), ("top", n_roi), ("bottom", s_roi), ("left", w_roi), ("right", e_roi)):
        if not roi.any():
            raise ValueError(f"the {name} ghosting ROI holds no pixel (it fell outside the image, "
                             "where hazen gives NaN)")
        means[name] = float(img[roi].mean())
    psg = 100 * abs(((means["top"] + means["bottom"]) - (means["left"] + means["right"])) / (2 * means["central"]))
    return Ghosting(psg, means["central"], means["top"], means["bottom"], means["left"], means["right"], (cx, cy))
