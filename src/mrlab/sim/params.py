"""Derived line physics: from `SimParameters` (parameters.toml) the per-line constants
(Poiseuille resistance, inertance, wall compliance, delay) and the kernel's parameter
vectors. Longer tubing -> more compliance, resistance and delay."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mrlab.sim.parameters import SimParameters

AXIS_SECTIONS = ("angulation", "angulation", "insertion")  # line1 -> q1, line2 -> q2, line3 -> z

# Kernel parameter vector layout (one row per line).
P_AS, P_AH, P_AM = 0, 1, 2           # slave, human master, motor master areas (m^2)
P_CWM, P_CWS = 3, 4                  # wall+water compliance at the master / slave node (m^3/Pa)
P_VAM, P_VAS = 5, 6                  # trapped air volumes (m^3 at 1 atm)
P_PATM = 7
P_R, P_I = 8, 9                      # line resistance (Pa s/m^3), inertance (Pa s^2/m^3)
P_NDELAY = 10                        # transport delay in substeps
P_FS, P_FC, P_B = 11, 12, 13         # slave stiction, Coulomb (N), viscous (N s/m)
P_RIP, P_RIPK, P_RIPPH1, P_RIPPH2 = 14, 15, 16, 17
P_LEAKP, P_LEAKN = 18, 19
P_HFC, P_HB = 20, 21                 # human master friction (force-input mode)
P_KP, P_KFF, P_VMAX, P_KPP = 22, 23, 24, 25
P_XMAX = 26                          # slave stop (|x| <= XMAX)
P_LOADMODE, P_LOADK, P_LOADX0 = 27, 28, 29   # 0 none, 1 spring, 2 one-sided contact, 3 membrane
P_MK, P_MK2, P_MC, P_FP, P_DMG, P_FCUT, P_MU = 30, 31, 32, 33, 34, 35, 36
P_FCR, P_IMP = 37, 38
P_BU, P_TU = 39, 40                  # unsteady (rate-of-change) damping (N s/m) and its memory (s)
P_HD = 41                            # operator hand damping on the human master
P_HM, P_HK, P_HV, P_HDB = 42, 43, 44, 45  # hand mass (kg; 0 = the master is a position source), stiffness
                                     # (N/m), the operator's correction rate (1/s) and perception threshold (m)
NP = 46

LOAD_NONE, LOAD_SPRING, LOAD_CONTACT, LOAD_MEMBRANE = 0, 1, 2, 3


@dataclass(frozen=True)
class LineGeometry:
    """Derived hydraulics of one water line of `length_m` (why: these set delay and bandwidth)."""

    length_m: float
    resistance_pa_s_m3: float   # Poiseuille 128 mu L / (pi d^4), times tubing.friction_factor
    inertance_pa_s2_m3: float   # rho L / A_pipe
    compliance_m3_pa: float     # water + tube wall (Korteweg), whole line
    wave_speed_m_s: float
    delay_s: float


def line_geometry(params: SimParameters, length_m: float) -> LineGeometry:
    """Resistance, inertance, compliance and wave delay of a line (tube wall and water)."""
    if not (isinstance(length_m, (int, float)) and math.isfinite(length_m) and length_m > 0):
        raise ValueError(f"tubing_length_m must be a positive number, got {length_m!r}")
    fl, tb = params["fluid"], params["tubing"]
    d = tb["inner_diameter_m"]
    wall = 0.5 * (tb["outer_diameter_m"] - d)
    area = math.pi * d * d / 4.0
    # Korteweg: 1/K_eff = 1/K_water + d / (E e)
    inv_k = 1.0 / fl["bulk_modulus_pa"] + d / (tb["wall_modulus_pa"] * wall)
    compliance = area * length_m * inv_k
    c = 1.0 / math.sqrt(fl["density_kg_m3"] * inv_k)
    return LineGeometry(
        length_m=float(length_m),
        resistance_pa_s_m3=tb["friction_factor"] * 128.0 * fl["viscosity_pa_s"] * length_m / (math.pi * d**4),
        inertance_pa_s2_m3=fl["density_kg_m3"] * length_m / area,
        compliance_m3_pa=compliance,
        wave_speed_m_s=c,
        delay_s=length_m / c,
    )


def line_vectors(
    params: SimParameters,
    tubing_length_m: float | tuple[float, float, float],
    rng: np.random.Generator,
    hand_lines: tuple[int, ...] = (2,),
) -> np.ndarray:
    """(3, NP) kernel parameters for lines 1-3; friction ripple phases drawn from `rng`.
    `hand_lines`: the lines whose human master is held by the operator's hand in position
    input ([operator]; the insertion handle by default; the joystick's lines 0, 1 only on
    request, docs/simulator.md C3/C4)."""
    if isinstance(tubing_length_m, (int, float, np.integer, np.floating)):
        lengths: tuple[float, ...] = (float(tubing_length_m),) * 3
    else:
        lengths = tuple(tubing_length_m)
    if len(lengths) != 3:
        raise ValueError(f"tubing_length_m: need one length or three, got {tubing_length_m!r}")
    dt = params.substep_s
    tis = params["tissue"]
    out = np.zeros((3, NP))
    for i, (section, length) in enumerate(zip(AXIS_SECTIONS, lengths)):
        ax = params[section]
        geo = line_geometry(params, float(length))
        p = out[i]
        p[P_AS], p[P_AH], p[P_AM] = ax["slave_area_m2"], ax["human_area_m2"], ax["motor_area_m2"]
        p[P_CWM] = p[P_CWS] = 0.5 * geo.compliance_m3_pa
        p[P_VAM], p[P_VAS] = ax["master_air_m3"], ax["slave_air_m3"]
        p[P_PATM] = params["fluid"]["atmosphere_pa"]
        p[P_R], p[P_I] = geo.resistance_pa_s_m3, geo.inertance_pa_s2_m3
        p[P_NDELAY] = round(geo.delay_s / dt)
        p[P_FS], p[P_FC], p[P_B] = ax["stiction_n"], ax["coulomb_n"], ax["viscous_n_s_m"]
        p[P_BU], p[P_TU] = ax["unsteady_damping_n_s_m"], ax["unsteady_memory_s"]
        if p[P_BU] < 0 or not p[P_TU] > 0:
            raise ValueError(f"parameters: {section}_unsteady_damping_n_s_m must be >= 0 and {section}_unsteady_memory_s > 0")
        if p[P_FS] < p[P_FC]:
            raise ValueError(f"parameters: {section}_stiction_n must be >= {section}_coulomb_n")
        p[P_RIP] = ax["ripple"]
        p[P_RIPK] = 2 * math.pi / ax["ripple_wavelength_m"]
        p[P_RIPPH1], p[P_RIPPH2] = rng.uniform(0, 2 * math.pi, 2)
        p[P_LEAKP], p[P_LEAKN] = ax["leak_push_m3_pa_s"], ax["leak_pull_m3_pa_s"]
        p[P_HFC], p[P_HB] = ax["human_coulomb_n"], ax["human_viscous_n_s_m"]
        p[P_HD] = params.operator_hand_damping_n_s_m
        if i in hand_lines:  # the operator's hand on the backdrivable handle (parameters.toml [operator])
            p[P_HM], p[P_HK] = params.operator_hand_mass_kg, params.operator_hand_stiffness_n_m
            p[P_HV] = 2 * math.pi * params.operator_correction_bandwidth_hz
            p[P_HDB] = params.operator_perception_m
            if p[P_HM] > 0 and not p[P_HK] > 0:
                raise ValueError("parameters: operator_hand_stiffness_n_m must be > 0 when operator_hand_mass_kg > 0")
        p[P_KP] = 2 * math.pi * ax["servo_bandwidth_hz"]
        p[P_KFF], p[P_VMAX] = ax["servo_feedforward"], ax["servo_max_speed_m_s"]
        # Pressure loop gain from its bandwidth over the master-node compliance at 0 gauge.
        c_master = p[P_CWM] + p[P_VAM] / p[P_PATM]
        p[P_KPP] = 2 * math.pi * ax["pressure_loop_bandwidth_hz"] * c_master / p[P_AM]
        p[P_XMAX] = 0.5 * ax["stroke_m"]
        p[P_MK], p[P_MK2] = tis["membrane_stiffness_n_m"], tis["membrane_stiffness2_n_m2"]
        p[P_MC], p[P_FP] = tis["membrane_damping_n_s_m"], tis["puncture_force_n"]
        p[P_DMG], p[P_FCUT], p[P_MU] = tis["damage_per_newton"], tis["cutting_force_n"], tis["shaft_friction_n_m"]
        p[P_FCR], p[P_IMP] = tis["needle_buckling_n"], tis["needle_imperfection_m"]
    return out
