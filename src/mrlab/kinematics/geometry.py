"""Robot geometry: Table II values and the estimated link lengths, validated on load.

One `Geometry` (SI, radians) is shared by kinematics, simulator and validators. The
default comes from `geometry.toml` beside this module and is cached; `load_geometry(path)`
reads another file with the same keys. A bad value raises `SpecError` naming the key.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mrlab.errors import SpecError

_DEG = math.pi / 180.0


@dataclass(frozen=True)
class Geometry:
    """Nominal dimensions of the slave manipulator (m, rad); see geometry.toml for sources."""

    arch_radius_m: float  # R_a (G1)
    rail_length_m: float  # L_s (G2)
    stroke_min_m: float  # q1, q2 lower limit on the rail
    stroke_max_m: float  # q1, q2 upper limit on the rail
    arch_rotation_max_rad: float  # |phi_a| limit (G8)
    rail_separation_m: float  # l_{1-2}
    link1_m: float  # l_1
    link2_m: float  # l_2
    coupler_m: float  # d_1
    coupler_arm_m: float  # D_1
    coupler_angle_rad: float  # fixed output-to-coupler angle varphi_1
    rail_offset_m: float  # L_x
    plane_offset_m: float  # L_z (negative: four-bar plane below the arch mount)
    handle_l1_m: float  # L_1
    handle_l2_m: float  # L_2
    slide_offset_m: float  # L_3 (p_1 = s - L_3, s the handle-to-pivot distance)
    pivot_arm_m: float  # L_4
    pivot_arm_angle_rad: float  # phi_4
    needle_length_m: float  # usable needle below the pivot (K2: 12 cm)
    needle_cylinder_m: float  # L_n (G5)
    sagittal_min_rad: float  # G9
    sagittal_max_rad: float
    axial_min_rad: float
    axial_max_rad: float

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"geometry {f.name!r} must be a finite number, got {value!r}")
        positive = (
            "arch_radius_m rail_length_m rail_separation_m link1_m link2_m coupler_m "
            "coupler_arm_m pivot_arm_m needle_length_m needle_cylinder_m"
        ).split()
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(f"geometry {name!r} must be > 0, got {getattr(self, name)!r}")
        if not 0 <= self.stroke_min_m < self.stroke_max_m <= self.rail_length_m:
            raise ValueError(
                "geometry 'stroke_min_m'/'stroke_max_m' must satisfy 0 <= min < max <= "
                f"rail_length_m ({self.rail_length_m}), got {self.stroke_min_m}..{self.stroke_max_m}"
            )
        if not 0 < self.arch_rotation_max_rad < math.pi / 2:
            raise ValueError("geometry 'arch_rotation_max_rad' must be in (0, 90 deg)")
        if not 0 < self.coupler_angle_rad < math.pi:
            raise ValueError("geometry 'coupler_angle_rad' must be in (0, 180 deg)")
        if self.sagittal_min_rad >= self.sagittal_max_rad:
            raise ValueError("geometry 'sagittal_min_rad' must be < 'sagittal_max_rad'")
        if self.axial_min_rad >= self.axial_max_rad:
            raise ValueError("geometry 'axial_min_rad' must be < 'axial_max_rad'")
        if self.pivot_z_m >= self.plane_offset_m:
            raise ValueError(
                "geometry 'pivot_arm_m'/'pivot_arm_angle_rad' must put the pivot below the "
                f"four-bar plane (pivot z {self.pivot_z_m:.4f} m >= plane_offset_m "
                f"{self.plane_offset_m:.4f} m)"
            )
        # The link-1/coupler body and link 2 must close the triangle over the whole stroke box.
        r13 = self.link1_to_p2_m
        base_min = self.rail_separation_m
        base_max = math.hypot(self.rail_separation_m, self.stroke_max_m - self.stroke_min_m)
        if not (abs(r13 - self.link2_m) < base_min and base_max < r13 + self.link2_m):
            raise ValueError(
                "geometry 'link1_m'/'link2_m'/'coupler_m'/'rail_separation_m': the four-bar "
                f"cannot close over the stroke box (|B1P2| = {r13:.4f} m, l2 = {self.link2_m} m, "
                f"base {base_min:.4f}..{base_max:.4f} m)"
            )

    @property
    def handle_offset_m(self) -> float:
        """L_1 + L_2: perpendicular offset of the needle axis from the coupler joint."""
        return self.handle_l1_m + self.handle_l2_m

    @property
    def pivot_x_m(self) -> float:
        return self.pivot_arm_m * math.cos(self.pivot_arm_angle_rad)

    @property
    def pivot_z_m(self) -> float:
        return -self.pivot_arm_m * math.sin(self.pivot_arm_angle_rad)

    @property
    def link1_to_p2_m(self) -> float:
        """|B1 P2|: the rigid link-1 + coupler body from the rail-1 joint to the link-2 joint."""
        c, s = math.cos(self.coupler_angle_rad), math.sin(self.coupler_angle_rad)
        return math.hypot(self.link1_m + self.coupler_m * c, self.coupler_m * s)


def stroke_limits(geometry: Geometry | None = None) -> tuple[float, float]:
    """(min, max) actuator displacement q1, q2 in m; within the rail length (G2)."""
    g = geometry or load_geometry()
    return g.stroke_min_m, g.stroke_max_m


def mid_stroke_m(geometry: Geometry | None = None) -> float:
    """Carriage position on the rail (m) at mid-stroke: the origin of the logged
    displacements. Actuator topics (schemas/mrlab/actuators.proto), the simulator and the
    protocols give q1, q2 as displacements from mid-stroke; `forward`/`inverse` take
    absolute carriage positions within `stroke_limits()`. Convert with `absolute_stroke`
    and `displacement_from_mid`, never with an ad-hoc offset."""
    lo, hi = stroke_limits(geometry)
    return 0.5 * (lo + hi)


@overload
def absolute_stroke(q_from_mid_m: float, geometry: Geometry | None = None) -> float: ...
@overload
def absolute_stroke(q_from_mid_m: NDArray[np.floating], geometry: Geometry | None = None) -> NDArray[np.float64]: ...
@overload
def absolute_stroke(q_from_mid_m: ArrayLike, geometry: Geometry | None = None) -> float | NDArray[np.float64]: ...
def absolute_stroke(q_from_mid_m: ArrayLike, geometry: Geometry | None = None) -> float | NDArray[np.float64]:
    """Absolute carriage position (what `forward` takes) of a displacement from mid-stroke
    (what the actuator topics log). Arrays broadcast; a scalar stays a float."""
    mid = mid_stroke_m(geometry)
    if isinstance(q_from_mid_m, (int, float)):
        return mid + float(q_from_mid_m)
    return mid + np.asarray(q_from_mid_m, dtype=np.float64)


@overload
def displacement_from_mid(q_abs_m: float, geometry: Geometry | None = None) -> float: ...
@overload
def displacement_from_mid(q_abs_m: NDArray[np.floating], geometry: Geometry | None = None) -> NDArray[np.float64]: ...
@overload
def displacement_from_mid(q_abs_m: ArrayLike, geometry: Geometry | None = None) -> float | NDArray[np.float64]: ...
def displacement_from_mid(q_abs_m: ArrayLike, geometry: Geometry | None = None) -> float | NDArray[np.float64]:
    """Inverse of `absolute_stroke`: displacement from mid-stroke of a carriage position
    (e.g. what `inverse` returns, as a logged or commanded q)."""
    mid = mid_stroke_m(geometry)
    if isinstance(q_abs_m, (int, float)):
        return float(q_abs_m) - mid
    return np.asarray(q_abs_m, dtype=np.float64) - mid


def angle_limits(geometry: Geometry | None = None) -> dict[str, tuple[float, float]]:
    """G9 needle angle ranges w.r.t. gravity (rad): 'sagittal' and 'axial' (min, max)."""
    g = geometry or load_geometry()
    return {
        "sagittal": (g.sagittal_min_rad, g.sagittal_max_rad),
        "axial": (g.axial_min_rad, g.axial_max_rad),
    }


def _from_mapping(data: dict[str, object], source: str) -> Geometry:
    known = {f.name for f in fields(Geometry)}
    values: dict[str, float] = {}
    for key, raw in data.items():
        name = key[:-4] + "_rad" if key.endswith("_deg") else key
        if name not in known:
            raise SpecError(f"{source}: unknown geometry key {key!r}")
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):
            raise SpecError(f"{source}: geometry key {key!r} must be a number, got {raw!r}")
        values[name] = float(raw) * (_DEG if key.endswith("_deg") else 1.0)
    missing = sorted(known - values.keys())
    if missing:
        raise SpecError(f"{source}: missing geometry keys {missing}")
    try:
        return Geometry(**values)
    except ValueError as err:
        raise SpecError(f"{source}: {err}") from err


def parse_geometry(text: str, source: str = "<geometry>") -> Geometry:
    """Geometry from TOML text (keys ending in _deg are converted to rad)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SpecError(f"{source}: not valid TOML: {err}") from err
    flat: dict[str, object] = {}
    for section, table in data.items():
        if not isinstance(table, dict):
            raise SpecError(f"{source}: top-level key {section!r} must be a [section]")
        flat.update(table)
    return _from_mapping(flat, source)


@lru_cache(maxsize=1)
def _default_geometry() -> Geometry:
    text = resources.files("mrlab.kinematics").joinpath("geometry.toml").read_text("utf-8")
    return parse_geometry(text, "mrlab/kinematics/geometry.toml")


def load_geometry(path: str | Path | None = None) -> Geometry:
    """The default (cached) geometry, or the one in `path`."""
    if path is None:
        return _default_geometry()
    p = Path(path)
    return parse_geometry(p.read_text("utf-8"), str(p))
