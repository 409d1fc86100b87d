"""A series' acquisition (the MR "protocol": sequence, TR, TE, flip angle, slice, pixel
spacing...) in SI, its conformance to a spec (M1) and the comparison of two.

Named `Acquisition` so "protocol" in mrlab means only the bench experiment protocols
(`mrlab.protocols`). The stored names keep the older word: check IDs
`scan.protocol.<field>.<configuration>` and the run metadata key `scan_protocol`, so the
catalog's history stays comparable. Pure: the DICOM edge (`mrlab.scan.dicom`) fills
`Acquisition`; nothing here reads files.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Acquisition:
    """The acquisition parameters of one series, in SI (s, rad, m, Hz, T)."""

    modality: str
    manufacturer: str
    model: str
    field_strength_t: float
    scanning_sequence: tuple[str, ...]  # DICOM (0018,0020): SE, GR, IR, EP, RM
    sequence_variant: tuple[str, ...]
    tr_s: float
    te_s: float
    flip_rad: float
    rows: int
    cols: int
    pixel_spacing_m: tuple[float, float]  # (between rows, between columns)
    slice_thickness_m: float
    bandwidth_hz_per_px: float
    nsa: float
    orientation: str  # "transverse", "sagittal", "coronal" or "oblique"
    receive_coil: str = ""  # DICOM ReceiveCoilName: which coil (the report trends per scanner and coil)
    station: str = ""  # DICOM StationName: which scanner of that model

    @property
    def fov_m(self) -> tuple[float, float]:
        """Field of view (rows direction, columns direction) = matrix x spacing."""
        return self.rows * self.pixel_spacing_m[0], self.cols * self.pixel_spacing_m[1]

    @property
    def voxel_m3(self) -> float:
        return self.pixel_spacing_m[0] * self.pixel_spacing_m[1] * self.slice_thickness_m

    @property
    def is_spin_echo(self) -> bool:
        """Spin echo: SE in the scanning sequence and no gradient-echo (GR) component."""
        seq = {s.upper() for s in self.scanning_sequence}
        return "SE" in seq and "GR" not in seq

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["fov_m"] = self.fov_m
        return d


# Fields that must agree between a baseline and a robot scan for an SNR/geometry comparison.
COMPARED_FIELDS: tuple[str, ...] = (
    "modality", "scanning_sequence", "tr_s", "te_s", "flip_rad", "rows", "cols",
    "pixel_spacing_m", "slice_thickness_m", "bandwidth_hz_per_px", "nsa", "orientation",
    "field_strength_t",
)


def acquisition_differences(a: Acquisition, b: Acquisition, rel_tol: float = 1e-3) -> list[str]:
    """Human-readable differences between two protocols in the fields SNR depends on."""
    if not rel_tol >= 0:
        raise ValueError(f"rel_tol must be >= 0, got {rel_tol}")
    out = []
    for name in COMPARED_FIELDS:
        va, vb = getattr(a, name), getattr(b, name)
        if not _same(va, vb, rel_tol):
            out.append(f"{name}: {va!r} vs {vb!r}")
    return out


def _same(a: Any, b: Any, rel_tol: float) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        if math.isnan(a) and math.isnan(b):
            return True
        return math.isclose(a, b, rel_tol=rel_tol, abs_tol=1e-12)
    if isinstance(a, tuple) and isinstance(b, tuple) and len(a) == len(b):
        return all(_same(x, y, rel_tol) for x, y in zip(a, b))
    return bool(a == b)


@dataclass(frozen=True)
class AcquisitionSpec:
    """A required protocol (e.g. M1) with the tolerance for each numeric field.

    Values come from the spec (SPECS.md M1); tolerances say how closely a DICOM value must
    match (e.g. 0.98 mm quoted to 10 um means +-0.005 mm).
    """

    spec_id: str
    spin_echo: bool
    tr_s: float
    te_s: float
    flip_rad: float
    fov_m: tuple[float, float]
    pixel_spacing_m: tuple[float, float]
    tr_tol_s: float = 1e-3
    te_tol_s: float = 1e-3
    flip_tol_rad: float = float(np.deg2rad(1.0))
    fov_tol_m: float = 1e-3
    pixel_tol_m: float = 5e-6
    spec_version: str = ""

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name.endswith("_tol_s") or f.name.endswith("_tol_m") or f.name.endswith("_tol_rad"):
                v = getattr(self, f.name)
                if not (v >= 0 and math.isfinite(v)):
                    raise ValueError(f"{f.name} must be a finite tolerance >= 0, got {v}")


def acquisition_conformance(p: Acquisition, spec: AcquisitionSpec) -> list[dict[str, Any]]:
    """Per-field conformance of `p` to `spec`: dicts with field, status, value, required, reason.

    A missing (NaN) DICOM value is 'inconclusive', never a pass.
    """
    rows: list[dict[str, Any]] = []

    def num(name: str, value: float, required: float, tol: float, unit: str) -> None:
        if value is None or not math.isfinite(value):
            rows.append(dict(field=name, status="inconclusive", value=value, required=required,
                             tolerance=tol, unit=unit, reason=f"{name} is missing from the DICOM header"))
            return
        dev = value - required
        ok = abs(dev) <= tol
        rows.append(dict(
            field=name, status="pass" if ok else "fail", value=value, required=required,
            tolerance=tol, unit=unit, margin=tol - abs(dev),
            reason=(f"{name} = {value:.6g} {unit}, required {required:.6g} +- {tol:.3g} {unit}"
                    + ("" if ok else f" (off by {dev:+.6g} {unit})")),
        ))

    seq = "/".join(p.scanning_sequence) or "unknown"
    if spec.spin_echo:
        ok = p.is_spin_echo
        rows.append(dict(field="sequence", status="pass" if ok else "fail", value=seq,
                         required="SE", tolerance=None, unit="",
                         reason=f"scanning sequence {seq}" + ("" if ok else ", spin echo (SE without GR) required")))
    num("tr_s", p.tr_s, spec.tr_s, spec.tr_tol_s, "s")
    num("te_s", p.te_s, spec.te_s, spec.te_tol_s, "s")
    num("flip_rad", p.flip_rad, spec.flip_rad, spec.flip_tol_rad, "rad")
    fov = p.fov_m
    num("fov_rows_m", fov[0], spec.fov_m[0], spec.fov_tol_m, "m")
    num("fov_cols_m", fov[1], spec.fov_m[1], spec.fov_tol_m, "m")
    num("pixel_spacing_rows_m", p.pixel_spacing_m[0], spec.pixel_spacing_m[0], spec.pixel_tol_m, "m")
    num("pixel_spacing_cols_m", p.pixel_spacing_m[1], spec.pixel_spacing_m[1], spec.pixel_tol_m, "m")
    return rows
