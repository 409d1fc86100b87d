"""Generated axial ACR series with known geometry, SNR, uniformity and ghosting (pure numpy):
the known truth the ACR measurements are tested and documented against."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.special import i0e, i1e

from mrlab.scan.acquisition import Acquisition
from mrlab.scan.dicom import orientation_name
from mrlab.scan.series import ScanImage, ScanSeries

TRANSVERSE_IOP = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)  # columns run L-R, rows run A-P

SPACING_MM = 0.9765625  # 250 mm / 256


def ellipse_coverage(n: int, centre_rc: tuple[float, float], radii_rc: tuple[float, float],
                     oversample: int = 8) -> NDArray[np.float64]:
    """Fraction of each pixel inside the ellipse (anti-aliased: sub-pixel exact edges)."""
    off = (np.arange(oversample) + 0.5) / oversample - 0.5
    y = (np.arange(n)[:, None] + off[None, :]).ravel()
    x = y
    inside = (((y - centre_rc[0]) / radii_rc[0]) ** 2)[:, None] + (((x - centre_rc[1]) / radii_rc[1]) ** 2)[None, :] <= 1
    coverage: NDArray[np.float64] = inside.reshape(n, oversample, n, oversample).mean(axis=(1, 3))
    return coverage


def acr_series(*, n: int = 256, spacing_mm: float = SPACING_MM, diameter_mm: tuple[float, float] = (190.0, 190.0),
               offset_px: tuple[float, float] = (0.0, 0.0), signal: float = 1000.0, sigma: float = 10.0,
               gradient: float = 0.0, ghost_level: float = 0.0, seed: int = 0, slices: int = 11,
               iop: tuple[float, ...] = TRANSVERSE_IOP, uid: str = "acr") -> ScanSeries:
    """11 axial slices of a disc (diameters along (columns, rows) in mm), Rician noise of SD
    sigma per channel. Slice 1 carries a 29 mm ring like the real one (hazen's slice-1 marker); slice 7 a
    left-right signal gradient (signal x (1 + gradient x x / radius)) and, above and below
    the phantom, a constant "ghost" of ghost_level x signal."""
    rng = np.random.default_rng(seed)
    centre = (n / 2 - 0.5 + offset_px[1], n / 2 - 0.5 + offset_px[0])  # (row, col)
    radii = (diameter_mm[1] / 2 / spacing_mm, diameter_mm[0] / 2 / spacing_mm)  # (rows, cols) px
    cov = ellipse_coverage(n, centre, radii)
    yy, xx = np.mgrid[:n, :n].astype(np.float64)
    images = []

    proto = Acquisition(modality="MR", manufacturer="SYNTH", model="ACR phantom", field_strength_t=1.5,
                     scanning_sequence=("SE",), sequence_variant=("NONE",), tr_s=0.5, te_s=0.02,
                     flip_rad=math.pi / 2, rows=n, cols=n, pixel_spacing_m=(spacing_mm * 1e-3,) * 2,
                     slice_thickness_m=5e-3, bandwidth_hz_per_px=130.0, nsa=1.0,
                     orientation=orientation_name(list(iop)))
    for k in range(slices):
        truth = signal * cov
        if k == 0:  # a dark ring, 29 mm across, 3.5 mm thick, darker inside, up and left of the centre
            rc = (centre[0] - 45 / spacing_mm, centre[1] - 45 / spacing_mm)
            d = np.hypot(yy - rc[0], xx - rc[1]) * spacing_mm
            truth = np.where(d < 11.0, 0.6 * truth, np.where(d < 14.5, 0.02 * truth, truth))
        if k == 6:
            truth = truth * (1 + gradient * (xx - centre[1]) / radii[1])
            band = (np.abs(xx - centre[1]) < radii[1]) & (np.abs(yy - centre[0]) > radii[0] + 3)
            truth = truth + ghost_level * signal * band
        re = truth + rng.normal(0, sigma, truth.shape)
        im = rng.normal(0, sigma, truth.shape)
        px = np.clip(np.rint(np.hypot(re, im)), 0, 65535).astype(np.uint16)
        images.append(ScanImage(pixels=px, acquisition=proto, source=f"{uid}/{k}.dcm", series_uid=uid, study_uid="study",
                                sop_uid=f"{uid}.{k}", series_number=1, instance_number=k + 1, description="ACR",
                                orientation_cosines=tuple(iop), position_m=(0.0, 0.0, k * 0.01)))
    return ScanSeries(uid, "study", 1, "ACR", proto, tuple(images))


def rice_mean(nu: float, sigma: float) -> float:
    """Mean of |nu + complex Gaussian noise of SD sigma per channel| (Rice distribution)."""

    x = nu * nu / (4 * sigma * sigma)
    mean: float = sigma * math.sqrt(math.pi / 2) * ((1 + 2 * x) * i0e(x) + 2 * x * i1e(x))  # scipy is untyped
    return mean
