"""The simulator's physical parameters: `parameters.toml` (nominal value, tolerance, unit,
source for each) loaded into `SimParameters`, the frozen dataclass every simulator entry
point runs on. Why flat names (`angulation_coulomb_n`): a Monte Carlo draw or a fit is
then `params.replace(angulation_coulomb_n=5.0)`."""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

PARAMETERS_FILE = Path(__file__).with_name("parameters.toml")
SECTIONS = ("integration", "fluid", "tubing", "angulation", "insertion", "tissue", "sensors", "operator")
AGREEMENT = "agreement"  # the reproduction's agreement bands (mrlab.reproduce.figures), not parameters


@dataclass(frozen=True)
class ParameterInfo:
    """One entry of the parameter file: nominal `value`, `tolerance` (half-width of the
    plausible range, same unit; 0 = fixed), `unit`, `source` (paper ID or "estimated")."""

    name: str
    section: str
    value: float
    tolerance: float
    unit: str
    source: str

    @property
    def low(self) -> float:
        return self.value - self.tolerance

    @property
    def high(self) -> float:
        return self.value + self.tolerance


@dataclass(frozen=True)
class SimParameters:
    """Every physical parameter of the simulator (SI; names `<section>_<name>`, see
    parameters.toml for units, tolerances and sources)."""

    # [integration]
    integration_substep_s: float
    integration_line_segments: float
    # [fluid]
    fluid_density_kg_m3: float
    fluid_viscosity_pa_s: float
    fluid_bulk_modulus_pa: float
    fluid_atmosphere_pa: float
    # [tubing]
    tubing_inner_diameter_m: float
    tubing_outer_diameter_m: float
    tubing_wall_modulus_pa: float
    tubing_friction_factor: float
    # [angulation]
    angulation_slave_area_m2: float
    angulation_human_area_m2: float
    angulation_motor_area_m2: float
    angulation_stroke_m: float
    angulation_master_air_m3: float
    angulation_slave_air_m3: float
    angulation_stiction_n: float
    angulation_coulomb_n: float
    angulation_viscous_n_s_m: float
    angulation_unsteady_damping_n_s_m: float
    angulation_unsteady_memory_s: float
    angulation_ripple: float
    angulation_ripple_wavelength_m: float
    angulation_leak_push_m3_pa_s: float
    angulation_leak_pull_m3_pa_s: float
    angulation_human_coulomb_n: float
    angulation_human_viscous_n_s_m: float
    angulation_servo_bandwidth_hz: float
    angulation_servo_feedforward: float
    angulation_servo_max_speed_m_s: float
    angulation_pressure_loop_bandwidth_hz: float
    # [insertion]
    insertion_slave_area_m2: float
    insertion_human_area_m2: float
    insertion_motor_area_m2: float
    insertion_stroke_m: float
    insertion_master_air_m3: float
    insertion_slave_air_m3: float
    insertion_stiction_n: float
    insertion_coulomb_n: float
    insertion_viscous_n_s_m: float
    insertion_unsteady_damping_n_s_m: float
    insertion_unsteady_memory_s: float
    insertion_ripple: float
    insertion_ripple_wavelength_m: float
    insertion_leak_push_m3_pa_s: float
    insertion_leak_pull_m3_pa_s: float
    insertion_human_coulomb_n: float
    insertion_human_viscous_n_s_m: float
    insertion_servo_bandwidth_hz: float
    insertion_servo_feedforward: float
    insertion_servo_max_speed_m_s: float
    insertion_pressure_loop_bandwidth_hz: float
    # [tissue]
    tissue_membrane_stiffness_n_m: float
    tissue_membrane_stiffness2_n_m2: float
    tissue_membrane_damping_n_s_m: float
    tissue_puncture_force_n: float
    tissue_damage_per_newton: float
    tissue_cutting_force_n: float
    tissue_shaft_friction_n_m: float
    tissue_needle_buckling_n: float
    tissue_needle_imperfection_m: float
    # [sensors]
    sensors_pressure_noise_pa: float
    sensors_pressure_rate_hz: float
    sensors_encoder_resolution_m: float
    sensors_slave_position_noise_m: float
    sensors_force_noise_n: float
    sensors_imu_rate_hz: float
    sensors_imu_noise_rad: float
    sensors_imu_bias_rad: float
    sensors_imu_mount_x_rad: float
    sensors_imu_mount_y_rad: float
    # [operator]
    operator_hand_damping_n_s_m: float
    operator_hand_mass_kg: float
    operator_hand_stiffness_n_m: float
    operator_correction_bandwidth_hz: float
    operator_perception_m: float
    operator_visual_delay_s: float
    operator_tracking_gain: float
    operator_drift_m: float
    operator_drift_hz: float

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"parameters: {f.name!r} must be a finite number, got {v!r}")
            object.__setattr__(self, f.name, float(v))
        if not 1e-6 <= self.integration_substep_s <= 1e-3:
            raise ValueError(f"parameters: integration_substep_s must be in [1e-6, 1e-3] s, got {self.integration_substep_s}")
        if self.integration_line_segments != int(self.integration_line_segments) or not 2 <= self.integration_line_segments <= 256:
            raise ValueError(f"parameters: integration_line_segments must be an integer in [2, 256], got {self.integration_line_segments}")

    def replace(self, **changes: float) -> SimParameters:
        """A copy with some parameters changed; unknown names raise ValueError."""
        unknown = set(changes) - set(names())
        if unknown:
            raise ValueError(f"parameters: unknown parameter(s) {sorted(unknown)}")
        return dataclasses.replace(self, **changes)

    def __getitem__(self, section: str) -> dict[str, float]:
        """One section as {name: value} without its prefix (e.g. p["angulation"]["coulomb_n"])."""
        if section not in SECTIONS:
            raise KeyError(section)
        pre = section + "_"
        return {f[len(pre):]: v for f, v in self.to_dict().items() if f.startswith(pre)}

    def to_dict(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> SimParameters:
        """Parameters as written by `to_json` (e.g. a simulated run's `params` metadata);
        names missing from it take their nominal value."""
        d = json.loads(text)
        if not isinstance(d, dict):
            raise ValueError("parameters: JSON must be an object of name -> value")
        return load_parameters().replace(**d)

    def changed(self) -> dict[str, float]:
        """The parameters that differ from the nominal file, name -> value."""
        nom = load_parameters().to_dict()
        return {k: v for k, v in self.to_dict().items() if v != nom[k]}

    @property
    def substep_s(self) -> float:
        return self.integration_substep_s

    @property
    def line_segments(self) -> int:
        return int(self.integration_line_segments)


@lru_cache(maxsize=4)
def _doc(path: Path) -> dict[str, Any]:
    return tomllib.loads(path.read_text())


def agreement_table(path: Path = PARAMETERS_FILE) -> dict[str, Any]:
    """The file's [agreement] table (held_out, figures) as parsed; {} when absent."""
    table = _doc(path).get(AGREEMENT, {})
    if not isinstance(table, dict):
        raise ValueError(f"{path.name}: [{AGREEMENT}] must be a table")
    return table


@lru_cache(maxsize=4)
def _read(path: Path) -> tuple[ParameterInfo, ...]:
    out = []
    for section, table in _doc(path).items():
        if section == AGREEMENT:
            continue
        if section not in SECTIONS:
            raise ValueError(f"{path.name}: unknown section [{section}]")
        for key, entry in table.items():
            where = f"{path.name}: {section}.{key}"
            if not isinstance(entry, dict) or set(entry) != {"value", "tolerance", "unit", "source"}:
                raise ValueError(f"{where}: need value, tolerance, unit and source")
            tol = float(entry["tolerance"])
            if not (math.isfinite(tol) and tol >= 0):
                raise ValueError(f"{where}: tolerance must be >= 0")
            out.append(ParameterInfo(f"{section}_{key}", section, float(entry["value"]), tol,
                                     str(entry["unit"]), str(entry["source"])))  # fmt: skip
    return tuple(out)


def parameter_info(path: Path = PARAMETERS_FILE) -> dict[str, ParameterInfo]:
    """Name -> ParameterInfo for every entry of the parameter file, in file order."""
    return {p.name: p for p in _read(path)}


def names() -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(SimParameters))


def load_parameters(path: Path = PARAMETERS_FILE, **changes: float) -> SimParameters:
    """The nominal parameters of the file, with `changes` (flat names) applied."""
    info = parameter_info(path)
    missing, extra = set(names()) - set(info), set(info) - set(names())
    if missing or extra:
        raise ValueError(f"{path.name}: missing {sorted(missing)}, not simulator parameters {sorted(extra)}")
    return SimParameters(**{k: p.value for k, p in info.items()}).replace(**changes)


def coerce(params: SimParameters | Mapping[str, Any] | None) -> SimParameters:
    """None -> nominal; a mapping of flat names -> nominal with those changes."""
    if params is None:
        return load_parameters()
    if isinstance(params, SimParameters):
        return params
    if isinstance(params, Mapping):
        return load_parameters(**dict(params))
    raise TypeError(f"params: need SimParameters or a mapping of names, got {type(params).__name__}")
