"""The simulator behind the device port: `mrlab.sim.robot.Robot`'s physics kernel,
stepped once per control cycle. `read(now, dt)` advances the physics by `dt` under the
last written command and returns the sensors at `now`; `write` stores the next command.

Per cycle the adapter calls the kernel directly with preallocated arrays (~8 us) and
reads the non-IMU sensors with a scalar copy of `SensorModel.measure` (same formulas and
noise stream source), because the array path costs ~110 us per single sample; the IMU
uses the simulator's own model at its 100 Hz rate. `tests/devices/test_sim_adapter.py`
checks the result equals `Robot.step` exactly with noise off."""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from mrlab.devices.port import MEASURED_SIGNALS, Capabilities, CommandMode, DeviceAdapter, DeviceCommand, Sample

_NOISE_BLOCK = 1024


class SimAdapter(DeviceAdapter):
    """`tubing_length_m`: one length for all lines, or per line (G4); `setup`: the bench
    loads (`mrlab.sim.robot.Setup`); `params`: SimParams or overrides mapping."""

    name = "sim"

    def __init__(self, *, tubing_length_m: float | tuple[float, float, float] = 6.1, seed: int = 0,
                 params=None, setup=None) -> None:  # fmt: skip
        super().__init__()
        self.tubing_length_m = tubing_length_m
        self.seed = seed
        self.params = params
        self.setup = setup
        self.robot = None
        self.capabilities = Capabilities(
            command_modes=frozenset({CommandMode.POSITION, CommandMode.PRESSURE, CommandMode.HUMAN}),
            simulated=True,
        )

    def _on_configure(self) -> None:
        from mrlab.sim.params import SimParams
        from mrlab.sim.robot import Robot

        params = self.params
        if isinstance(params, Mapping):
            params = SimParams.load(params)
        self.robot = Robot(params, tubing_length_m=self.tubing_length_m, seed=self.seed, setup=self.setup)

    def _on_activate(self, now_s: float) -> None:
        from mrlab.sim import kernel as K

        r = self.robot
        warm = np.zeros((1, 3))
        r.advance(1e-3, warm, warm, warm, warm, warm, np.zeros((1, 3, K.NO)))  # JIT compile here, not in the loop
        r.reset()
        self._K = K
        self._hum = np.zeros((1, 3))
        self._hmode = np.zeros((1, 3))
        self._mref = np.zeros((1, 3))
        self._pref = np.zeros((1, 3))
        self._ploop = np.zeros((1, 3))
        self._out = np.zeros((1, 3, K.NO))
        self._human_last = [0.0, 0.0, 0.0]
        self._estopped = False
        sens = r.sensors
        self._enc = sens.encoder_m
        self._noise = np.empty((0, 8))
        self._gi = 0
        self._imu_next_s = 0.0
        self._imu: dict[str, float] | None = None
        self._sample: Sample = {k: 0.0 for k in MEASURED_SIGNALS}
        self._fill(r.t_s)

    def read(self, now_s: float, dt_s: float) -> Sample:
        r = self.robot
        r.advance(dt_s, self._hum, self._hmode, self._mref, self._pref, self._ploop, self._out)
        self._fill(r.t_s)
        return self._sample

    def write(self, now_s: float, dt_s: float, command: DeviceCommand) -> None:
        o = self._out[0]
        K = self._K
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
        for i, v in enumerate((command.human_q1_m, command.human_q2_m, command.human_z_m)):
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

    def _fill(self, t_s: float) -> None:
        """The sensors of the current kernel output: a scalar copy of SensorModel.measure."""
        K = self._K
        sens = self.robot.sensors
        if self._gi >= self._noise.shape[0]:
            self._noise = sens.rng.standard_normal((_NOISE_BLOCK, 8))
            self._gi = 0
        g = self._noise[self._gi].tolist()
        self._gi += 1
        o = self._out[0].tolist()
        enc = self._enc
        s = self._sample
        sn, pn, fnz = sens.slave_noise_m, sens.pressure_noise_pa, sens.force_noise_n
        for i, ax in enumerate(("q1", "q2", "z")):
            oi = o[i]
            s["slave_" + ax] = oi[K.O_XS] + sn * g[i]
            s["master_" + ax] = round(oi[K.O_XH] / enc) * enc if enc > 0 else oi[K.O_XH]
            s["motor_" + ax] = round(oi[K.O_XM] / enc) * enc if enc > 0 else oi[K.O_XM]
            s[f"line{i + 1}"] = oi[K.O_PM] + pn * g[3 + i]
        s["needle_force"] = o[2][K.O_FLOAD] + fnz * g[6]
        s["needle_deflection"] = o[2][K.O_DEFL]
        s["master_force"] = o[2][K.O_FH] + fnz * g[7]
        if self._imu is None or t_s + 1e-12 >= self._imu_next_s:
            pose = sens.imu(np.asarray(o[0][K.O_XS]), np.asarray(o[1][K.O_XS]))
            self._imu = {k: float(v) for k, v in pose.items()}
            self._imu_next_s = (math.floor(t_s * sens.imu_rate_hz + 1e-9) + 1) / sens.imu_rate_hz
        s.update(self._imu)
