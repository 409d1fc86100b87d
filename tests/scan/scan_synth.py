"""Synthetic MR phantoms with known SNR and geometry for the scan tests."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from mrlab.scan.acquisition import Acquisition
from mrlab.scan.series import ScanImage, ScanSeries

SAGITTAL_IOP = (0.0, 1.0, 0.0, 0.0, 0.0, -1.0)  # columns run A-P, rows run S-I
TRANSVERSE_IOP = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)  # columns run L-R, rows run A-P


def ellipse_coverage(n: int, centre_rc: tuple[float, float], radii_rc: tuple[float, float],
                     oversample: int = 8) -> np.ndarray:
    """Fraction of each pixel inside the ellipse (anti-aliased, so edges are sub-pixel exact)."""
    off = (np.arange(oversample) + 0.5) / oversample - 0.5
    y = (np.arange(n)[:, None] + off[None, :]).ravel()
    yy = ((y - centre_rc[0]) / radii_rc[0]) ** 2
    x = (np.arange(n)[:, None] + off[None, :]).ravel()
    xx = ((x - centre_rc[1]) / radii_rc[1]) ** 2
    inside = (yy[:, None] + xx[None, :]) <= 1.0
    return inside.reshape(n, oversample, n, oversample).mean(axis=(1, 3))


def magnitude_image(coverage: np.ndarray, signal: float, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """|signal x coverage + complex Gaussian noise of SD sigma per channel| (Rician/Rayleigh)."""
    re = signal * coverage + rng.normal(0, sigma, coverage.shape)
    im = rng.normal(0, sigma, coverage.shape)
    return np.hypot(re, im)


def synth_acquisition(orientation: str = "sagittal", **kw) -> Acquisition:
    """The acquisition parameters of a synthetic phantom series (M1's spin echo unless `kw` says otherwise)."""
    p = Acquisition(modality="MR", manufacturer="SYNTH", model="phantom", field_strength_t=1.5,
                 scanning_sequence=("SE",), sequence_variant=("NONE",), tr_s=0.5, te_s=0.02,
                 flip_rad=math.pi / 2, rows=256, cols=256, pixel_spacing_m=(0.98e-3, 0.98e-3),
                 slice_thickness_m=5e-3, bandwidth_hz_per_px=130.0, nsa=1.0, orientation=orientation)
    return replace(p, **kw)


def series(pixels: np.ndarray, uid: str, acquisition: Acquisition | None = None, iop=SAGITTAL_IOP,
           number: int = 1) -> ScanSeries:
    acquisition = acquisition or synth_acquisition()
    img = ScanImage(pixels=pixels, acquisition=acquisition, source=f"{uid}.dcm", series_uid=uid, study_uid="study",
                    sop_uid=f"{uid}.1", series_number=number, instance_number=1, description=uid,
                    orientation_cosines=tuple(iop), position_m=(0.0, 0.0, 0.0))
    return ScanSeries(uid, "study", number, uid, acquisition, (img,))
