"""The simulator behind the device port: `mrlab.sim.robot.Robot`'s physics kernel,
stepped once per control cycle. `read(now, dt)` advances the physics by `dt` under the
last written command and returns the sensors at `now`; `write` stores the next command.

Per cycle the adapter calls the kernel directly with preallocated arrays and reads the
sensors with the simulator's own sensor model (`SensorModel.measure_one`: the same
formulas, IMU error sources and FK table as batch runs), drawing its noise in blocks.
`tests/devices/test_sim_adapter.py` checks it against `Robot.step`.

With `operator=True` the human command is what a simulated operator intends while
following a displayed reference (C3): the adapter turns it into handle set-points through
`mrlab.sim.operator.ReferenceFollower`, and the operator's hand ([operator] in
parameters.toml) holds the handles of `hand_lines` (the insertion handle, as in batch
protocol runs; the joystick's lines only on request: docs/simulator.md, C3/C4). Offline
supervised runs and live sessions choose it by the same rule, `operator_follows`."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from mrlab.devices.port import MEASURED_SIGNALS, Capabilities, CommandMode, DeviceAdapter, DeviceCommand, Sample
from mrlab.errors import DeviceFault
from mrlab.sim import kernel as K
from mrlab.sim.fktable import fk_table
from mrlab.sim.operator import ReferenceFollower, Tracking
from mrlab.sim.parameters import SimParameters, coerce
from mrlab.sim.robot import Robot, Setup
from mrlab.sim.sensors import SensorModel

_NOISE_BLOCK = 1024
_MAX_STEP_S = 0.01


def operator_follows(reference: Any) -> bool:
    """Whether a session's human column is an operator following a displayed reference
    (a protocol with digital reference angles, C3) rather than the master's position."""
    return reference is not None and getattr(reference, "angles", None) is not None


def operator_centre(proto: Any) -> tuple[float, float]:
    """The pose (q1, q2 from mid-stroke, m) a followed reference path moves about: the
    protocol's `pose_q1_m`, `pose_q2_m` (C3), else mid-stroke."""
    params = getattr(proto, "params", None) or {}
    return float(params.get("pose_q1_m", 0.0)), float(params.get("pose_q2_m", 0.0))


def operator_lead(proto: Any) -> float:
    """The time over which a followed path reaches that pose from mid-stroke (the
    protocol's `lead_s`; 0 = from the start)."""
    params = getattr(proto, "params", None) or {}
    return float(params.get("lead_s", 0.0)) if "pose_q1_m" in params else 0.0


class SimAdapter(DeviceAdapter):
    """`tubing_length_m`: one length for all lines, or per line (G4); `setup`: the bench
    loads (`mrlab.sim.robot.Setup`); `params`: SimParameters, or a mapping of parameter names to values
    (changes to the nominal file); `operator`: the human command is an operator's intent
    following a displayed reference (module docstring), not the human master's position;
    `operator_centre_m`: the pose that reference moves about (`operator_centre`), reached
    over `operator_lead_s` (`operator_lead`);
    `hand_lines`: the lines whose handle the operator's hand then holds."""

    name = "sim"

    def __init__(self, *, tubing_length_m: float | tuple[float, float, float] = 6.1, seed: int = 0,
                 params: SimParameters | Mapping[str, Any] | None = None,
                 setup: Setup | Mapping[str, Any] | None = None,
                 setup_changes: Iterable[tuple[float, str, float]] = (), operator: bool = False,
                 operator_centre_m: tuple[float, float] = (0.0, 0.0), operator_lead_s: float = 0.0,
                 hand_lines: tuple[int, ...] = (2,)) -> None:  # fmt: skip
        super().__init__()
        self.operator = bool(operator)
        self.operator_centre_m = operator_centre_m
        self.operator_lead_s = operator_lead_s
        self.hand_lines = tuple(hand_lines)
        self.follower: ReferenceFollower | None = None
        self.setup_changes = sorted(setup_changes)  # (t_s, what, value): bench events of a protocol
        self.tubing_length_m = tubing_length_m
        self.seed = seed
        self.params = params
        self.setup = setup
        self.robot: Robot | None = None
        self.imu_fresh = False
        self.capabilities = Capabilities(
            command_modes=frozenset({CommandMode.POSITION, CommandMode.PRESSURE, CommandMode.HUMAN}),
            simulated=True,
        )

    def _on_configure(self) -> None:
        # Without `operator` the human command is the human master's position (an input
        # device's, or a protocol's standing in for it, the hand already in it), so the
        # hand model of offline protocol runs (`operator_hand_mass_kg`, N2) is off, as in
        # the twin. With it, the operator's hand holds the handles of `hand_lines`.
        params = coerce(self.params)
        if not self.operator:
            params = params.replace(operator_hand_mass_kg=0.0)
        self.robot = Robot(params, tubing_length_m=self.tubing_length_m, seed=self.seed, setup=self.setup,
                           hand_lines=self.hand_lines)

    def _configured(self) -> Robot:
        """The kernel `configure` built; the lifecycle (`DeviceAdapter`) orders configure first."""
        r = self.robot
        if r is None:
            raise DeviceFault("sim: not configured", adapter=self.name)
        return r

    def _on_activate(self, now_s: float) -> None:
        r = self._configured()
        warm = np.zeros((1, 3))
        r.advance(1e-3, warm, warm, warm, warm, warm, np.zeros((1, 3, K.NO)))  # JIT compile here, not in the loop
        r.reset()
        self._hum = np.zeros((1, 3))
        self._hmode = np.zeros((1, 3))
        self._mref = np.zeros((1, 3))
        self._pref = np.zeros((1, 3))
        self._ploop = np.zeros((1, 3))
        self._out = np.zeros((1, 3, K.NO))
        self._human_last = [0.0, 0.0, 0.0]
        self.follower = (ReferenceFollower(Tracking.from_params(r.params), self.seed, self.operator_centre_m,
                                           self.operator_lead_s)
                         if self.operator else None)
        self._estopped = False
        self._next_change = 0
        for _, what, _v in self.setup_changes:
            if what != "membrane_x0_m":
                raise DeviceFault(f"sim: unsupported setup change {what!r}", adapter=self.name)
        r.sensors.table = fk_table()  # built here (~1 s once per process), not in the loop
        self._noise = np.empty((0, 10))
        self._gi = 0
        self._sample: Sample = {k: 0.0 for k in MEASURED_SIGNALS}
        self._fill(r.sensors, r.t_s)

    def read(self, now_s: float, dt_s: float) -> Sample:
        r = self.robot
        if r is None:
            raise DeviceFault("sim: read before configure", adapter=self.name)
        while self._next_change < len(self.setup_changes) and self.setup_changes[self._next_change][0] <= now_s:
            _, what, value = self.setup_changes[self._next_change]
            if what == "membrane_x0_m":
                r.new_membrane(value)  # a fresh skin phantom (C1 trial)
            self._next_change += 1
        if dt_s > _MAX_STEP_S:  # a stalled loop: catch the physics up in bounded steps
            n = int(math.ceil(dt_s / _MAX_STEP_S))
            for _ in range(n):
                r.advance(dt_s / n, self._hum, self._hmode, self._mref, self._pref, self._ploop, self._out)
        else:
            r.advance(dt_s, self._hum, self._hmode, self._mref, self._pref, self._ploop, self._out)
        self._fill(r.sensors, r.t_s)
        return self._sample

    def write(self, now_s: float, dt_s: float, command: DeviceCommand) -> None:
        o = self._out[0]
        if command.estop or self._estopped:
            # e-stop: the motor servos stop where they are and hold (position loop)
            if not self._estopped:
                self._estopped = True
                for i in range(3):
                    self._mref[0, i] = o[i, K.O_XM]
                    self._ploop[0, i] = 0.0
            return
        h = self._hum[0]
        hl = self._human_last
        human = (command.human_q1_m, command.human_q2_m, command.human_z_m)
        if self.follower is not None:  # the operator's handle set-points for what they intend
            human = self.follower.step(now_s, human)
        for i, v in enumerate(human):
            if v == v:  # not NaN: the simulated operator moves the human master there
                hl[i] = v
            h[i] = hl[i]
        self._hmode[0, :] = 0.0
        f = command.human_force_n
        if f == f:  # a force on the insertion handle instead of a displacement
            h[2] = f
            self._hmode[0, 2] = 1.0
        m = self._mref[0]
        m[0], m[1], m[2] = command.q1_m, command.q2_m, command.z_m
        p = self._pref[0]
        p[0], p[1], p[2] = command.line1_pa, command.line2_pa, command.line3_pa
        pl = command.pressure_loop
        lp = self._ploop[0]
        lp[0], lp[1], lp[2] = pl & 1, (pl >> 1) & 1, (pl >> 2) & 1

    def _fill(self, sens: SensorModel, t_s: float) -> None:
        """The sensors of the current kernel output (the simulator's sensor model)."""
        if self._gi >= self._noise.shape[0]:
            self._noise = sens.noise(_NOISE_BLOCK)
            self._gi = 0
        g = self._noise[self._gi].tolist()
        self._gi += 1
        vals = sens.measure_one(t_s, self._out[0], g)
        self.imu_fresh = bool(vals.pop("imu_fresh"))  # whether this cycle produced a new IMU reading
        self._sample.update(vals)
