"""The simulated robot as a real-time stepping object: `Robot.step(dt_s, command) -> Sample`.

The device layer's simulator adapter wraps this class behind its `read(now, dt)` /
`write(now, dt, command)` port; time is passed in, never read from a clock. Batch runs
(`mrlab.sim.runner.simulate`) drive the same kernel in blocks.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mrlab.sim import kernel as K
from mrlab.sim.parameters import SimParameters, coerce
from mrlab.sim.params import (
    LOAD_CONTACT,
    LOAD_MEMBRANE,
    LOAD_NONE,
    LOAD_SPRING,
    P_LOADK,
    P_LOADMODE,
    P_LOADX0,
    line_vectors,
)
from mrlab.sim.sensors import SensorModel

AXES = ("q1", "q2", "z")


def _triple(name: str, v: Sequence[float], kind: Callable[[float], float] = float) -> tuple[float, float, float]:
    if len(v) != 3:
        raise ValueError(f"{name}: need 3 values (q1, q2, z), got {len(v)}")
    t = (kind(v[0]), kind(v[1]), kind(v[2]))
    if kind is float and not (math.isfinite(t[0]) and math.isfinite(t[1]) and math.isfinite(t[2])):
        raise ValueError(f"{name}: values must be finite, got {t}")
    return t


@dataclass(frozen=True)
class Command:
    """One cycle's inputs, per axis (q1, q2, z).

    human: bedside master input, a displacement in m, or a force in N (+ pushes fluid into
        the line) on the axes where `human_force` is True.
    motor_m: motorised master position setpoints (m), used where `pressure_loop` is False.
    pressure_pa: line pressure setpoints (Pa gauge) of the motor servos' pressure loop,
        used where `pressure_loop` is True (0 gauge is the C2 virtual fixture).
    mode, fault, angle_feedback: controller state echoed on /controller/state.
    """

    human: tuple[float, float, float] = (0.0, 0.0, 0.0)
    human_force: tuple[bool, bool, bool] = (False, False, False)
    motor_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    pressure_pa: tuple[float, float, float] = (0.0, 0.0, 0.0)
    pressure_loop: tuple[bool, bool, bool] = (False, False, False)
    mode: int = 0
    fault: int = 0
    angle_feedback: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "human", _triple("human", self.human))
        object.__setattr__(self, "motor_m", _triple("motor_m", self.motor_m))
        object.__setattr__(self, "pressure_pa", _triple("pressure_pa", self.pressure_pa))
        object.__setattr__(self, "human_force", _triple("human_force", self.human_force, bool))
        object.__setattr__(self, "pressure_loop", _triple("pressure_loop", self.pressure_loop, bool))

    @property
    def pressure_loop_mask(self) -> int:
        return sum(1 << i for i, on in enumerate(self.pressure_loop) if on)


@dataclass(frozen=True)
class Sample:
    """Every sensor reading of one cycle, SI, named as the registry's flat signals.

    Displacements in m, pressures in Pa gauge, forces in N, angles in rad. The IMU runs at
    its own rate (100 Hz): `imu_fresh` says whether this cycle produced a new reading
    (otherwise the imu_* fields hold the last one).
    """

    t_s: float
    slave_q1: float
    slave_q2: float
    slave_z: float
    master_q1: float
    master_q2: float
    master_z: float
    motor_q1: float
    motor_q2: float
    motor_z: float
    line1: float
    line2: float
    line3: float
    imu_qw: float
    imu_qx: float
    imu_qy: float
    imu_qz: float
    imu_theta: float
    imu_phi: float
    needle_force: float
    needle_deflection: float
    master_force: float
    cmd_q1: float
    cmd_q2: float
    cmd_z: float
    cmd_line1: float
    cmd_line2: float
    cmd_line3: float
    ctrl_mode: int
    ctrl_fault: int
    ctrl_pressure_loop: int
    ctrl_angle_feedback: int
    imu_fresh: bool = field(default=False)

    def as_dict(self) -> dict[str, float]:
        """Flat signal name -> value (without t_s and imu_fresh)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name not in ("t_s", "imu_fresh")}


@dataclass(frozen=True)
class Setup:
    """The bench around the slave: what loads each slave piston.

    load: per axis, "none", "spring" (load cell / spring of `stiffness_n_m` about `x0_m`),
    "contact" (one-sided obstacle at `x0_m`, pushing back when x > x0) or, on z only,
    "membrane" (the C1 skin phantom whose surface is at `x0_m`).
    """

    load: tuple[str, str, str] = ("none", "none", "none")
    stiffness_n_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    x0_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @classmethod
    def from_mapping(cls, m: Mapping[str, Any] | None) -> Setup:
        if not m:
            return cls()
        unknown = set(m) - {"load", "stiffness_n_m", "x0_m"}
        if unknown:
            raise ValueError(f"setup: unknown keys {sorted(unknown)}")
        return cls(
            load=tuple(m.get("load", ("none",) * 3)),
            stiffness_n_m=_triple("setup.stiffness_n_m", m.get("stiffness_n_m", (0.0,) * 3)),
            x0_m=_triple("setup.x0_m", m.get("x0_m", (0.0,) * 3)),
        )


_LOAD_CODES = {"none": LOAD_NONE, "spring": LOAD_SPRING, "contact": LOAD_CONTACT, "membrane": LOAD_MEMBRANE}


class Robot:
    """Three-axis hydrostatic master-slave robot: masters, lines, slaves, loads, sensors.

    `tubing_length_m`: one length for all lines or (line1, line2, line3). `seed` fixes the
    friction irregularities along the strokes, the sensor noise and the IMU bias.
    `hand_lines`: the lines whose human master the operator's hand holds ([operator];
    `params.line_vectors`).
    """

    def __init__(
        self,
        params: SimParameters | Mapping[str, Any] | None = None,
        *,
        tubing_length_m: float | tuple[float, float, float],
        seed: int = 0,
        setup: Setup | Mapping[str, Any] | None = None,
        hand_lines: tuple[int, ...] = (2,),
    ) -> None:
        self.params = coerce(params)
        self.hand_lines = tuple(hand_lines)
        self.tubing_length_m = tubing_length_m
        self.seed = int(seed)
        self.setup = setup if isinstance(setup, Setup) else Setup.from_mapping(setup)
        self.n_segments = self.params.line_segments
        self.substep_s = self.params.substep_s
        self.reset()

    def reset(self) -> None:
        """Back to rest at t = 0: zero displacements and gauge pressures, fresh tissue."""
        rng = np.random.default_rng(self.seed)
        self.p = line_vectors(self.params, self.tubing_length_m, rng, self.hand_lines)
        for i, (kind, k, x0) in enumerate(zip(self.setup.load, self.setup.stiffness_n_m, self.setup.x0_m)):
            if kind not in _LOAD_CODES:
                raise ValueError(f"setup.load[{i}]: unknown load {kind!r}; known: {', '.join(_LOAD_CODES)}")
            if kind == "membrane" and i != 2:
                raise ValueError("setup.load: the membrane load is only on the insertion axis (z)")
            self.p[i, P_LOADMODE] = _LOAD_CODES[kind]
            self.p[i, P_LOADK] = k
            self.p[i, P_LOADX0] = x0
        self.state, self.lp, self.lq = K.new_state(self.n_segments)
        self.sensors = SensorModel(self.params, rng)
        self.t_s = 0.0
        self._out = np.zeros((1, 3, K.NO))
        self._in = np.zeros((5, 1, 3))

    def new_membrane(self, x0_m: float) -> None:
        """Replace the skin phantom (C1 trials): intact, surface at `x0_m` on the z axis."""
        self.p[2, P_LOADX0] = x0_m
        self.state[2, K.S_PUNCT] = 0.0
        self.state[2, K.S_DMG] = 0.0
        self.state[2, K.S_FPREV] = 0.0

    def substeps(self, dt_s: float) -> int:
        if not (dt_s > 0 and np.isfinite(dt_s)):
            raise ValueError(f"dt_s must be a positive number, got {dt_s!r}")
        if dt_s > 0.1:
            raise ValueError(f"dt_s={dt_s} s is too long for one step; step at <= 0.1 s")
        return max(1, int(round(dt_s / self.substep_s)))

    def advance(self, dt_s: float, hum: NDArray[np.float64], hmode: NDArray[np.float64], mref: NDArray[np.float64], pref: NDArray[np.float64], ploop: NDArray[np.float64],
                out: NDArray[np.float64]) -> None:
        """Advance n = len(hum) cycles of `dt_s` each (arrays (n, 3)); physics only."""
        sub = self.substeps(dt_s)
        K.run_block(self.state, self.lp, self.lq, self.p, dt_s / sub, sub, hum, hmode, mref, pref, ploop, out)
        self.t_s += dt_s * hum.shape[0]

    def step(self, dt_s: float, command: Command) -> Sample:
        """Advance one control cycle of `dt_s` seconds under `command`; read every sensor."""
        i = self._in
        i[0, 0], i[1, 0] = command.human, command.human_force
        i[2, 0], i[3, 0], i[4, 0] = command.motor_m, command.pressure_pa, command.pressure_loop
        self.advance(dt_s, i[0], i[1], i[2], i[3], i[4], self._out)
        meas = self.sensors.measure_one(self.t_s, self._out[0])
        fresh = bool(meas.pop("imu_fresh"))  # the one flag among the readings
        return Sample(
            t_s=self.t_s,
            **meas,
            cmd_q1=command.motor_m[0],
            cmd_q2=command.motor_m[1],
            cmd_z=command.motor_m[2],
            cmd_line1=command.pressure_pa[0],
            cmd_line2=command.pressure_pa[1],
            cmd_line3=command.pressure_pa[2],
            ctrl_mode=int(command.mode),
            ctrl_fault=int(command.fault),
            ctrl_pressure_loop=command.pressure_loop_mask,
            ctrl_angle_feedback=int(bool(command.angle_feedback)),
            imu_fresh=fresh,
        )
