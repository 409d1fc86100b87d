"""The simulator behind the device port: `mrlab.sim.robot.Robot`'s physics kernel,
stepped once per control cycle. `read(now, dt)` advances the physics by `dt` under the
last written command and returns the sensors at `now`; `write` stores the next command.

Per cycle the adapter calls the kernel directly with preallocated arrays (~8 us) and
reads the non-IMU sensors with a scalar copy of `SensorModel.measure` (same formulas and
noise stream source), because the array path costs ~110 us per single sample; the IMU
is the simulator's `needle_pose` (forward kinematics) tabulated once at activation on a
0.5 mm grid and interpolated (quaternion, then the angles from it): one scalar FK costs
300-900 us, too much for one cycle. `tests/devices/test_sim_adapter.py` checks both paths
against `Robot.step` / `needle_pose`."""

from __future__ import annotations

import math

import numpy as np

from mrlab.devices.port import MEASURED_SIGNALS, Capabilities, CommandMode, DeviceAdapter, DeviceCommand, Sample
from mrlab.errors import DeviceFault

_NOISE_BLOCK = 1024
_GRID_M = 0.5e-3
_MAX_STEP_S = 0.01


class ImuTable:
    """`needle_pose` (quaternion w, x, y, z) on a regular (q1, q2) grid over the strokes;
    `pose(q1, q2)` interpolates bilinearly, renormalises, and derives theta and phi from
    the needle axis as `mrlab.kinematics.forward` does (theta = atan2(R13, -R23),
    phi = atan2(hypot(R13, R23), R33))."""

    def __init__(self, half_range_m: float, step_m: float = _GRID_M) -> None:
        from mrlab.sim.sensors import needle_pose

        n = int(math.ceil(2 * half_range_m / step_m)) + 1
        self.lo = -half_range_m
        self.step = step_m
        self.n = n
        g = self.lo + step_m * np.arange(n)
        q1, q2 = np.meshgrid(g, g, indexing="ij")
        pose = needle_pose(q1, q2)
        self.q = np.stack([pose[k] for k in ("imu_qw", "imu_qx", "imu_qy", "imu_qz")], axis=-1).tolist()

    def pose(self, q1_m: float, q2_m: float) -> tuple[float, float, float, float, float, float]:
        fx = (q1_m - self.lo) / self.step
        fy = (q2_m - self.lo) / self.step
        i = min(max(int(fx), 0), self.n - 2)
        j = min(max(int(fy), 0), self.n - 2)
        ax, ay = min(max(fx - i, 0.0), 1.0), min(max(fy - j, 0.0), 1.0)
        q = self.q
        a, b, c, d = q[i][j], q[i + 1][j], q[i][j + 1], q[i + 1][j + 1]
        w00, w10, w01, w11 = (1 - ax) * (1 - ay), ax * (1 - ay), (1 - ax) * ay, ax * ay
        w, x, y, z = (w00 * a[k] + w10 * b[k] + w01 * c[k] + w11 * d[k] for k in range(4))
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w / norm, x / norm, y / norm, z / norm
        r13 = 2 * (x * z + w * y)
        r23 = 2 * (y * z - w * x)
        r33 = 1 - 2 * (x * x + y * y)
        return w, x, y, z, math.atan2(r13, -r23), math.atan2(math.hypot(r13, r23), r33)


class SimAdapter(DeviceAdapter):
    """`tubing_length_m`: one length for all lines, or per line (G4); `setup`: the bench
    loads (`mrlab.sim.robot.Setup`); `params`: SimParameters, or a mapping of parameter names to values
    (changes to the nominal file)."""

    name = "sim"

    def __init__(self, *, tubing_length_m: float | tuple[float, float, float] = 6.1, seed: int = 0,
                 params=None, setup=None, setup_changes=()) -> None:  # fmt: skip
        super().__init__()
        self.setup_changes = sorted(setup_changes)  # (t_s, what, value): bench events of a protocol
        self.tubing_length_m = tubing_length_m
        self.seed = seed
        self.params = params
        self.setup = setup
        self.robot = None
        self._imu_table: ImuTable | None = None
        self.capabilities = Capabilities(
            command_modes=frozenset({CommandMode.POSITION, CommandMode.PRESSURE, CommandMode.HUMAN}),
            simulated=True,
        )

    def _on_configure(self) -> None:
        from mrlab.sim.robot import Robot

        self.robot = Robot(self.params, tubing_length_m=self.tubing_length_m, seed=self.seed, setup=self.setup)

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
        self._next_change = 0
        for _, what, _v in self.setup_changes:
            if what != "membrane_x0_m":
                raise DeviceFault(f"sim: unsupported setup change {what!r}", adapter=self.name)
        sens = r.sensors
        self._enc = sens.encoder_m
        self._noise = np.empty((0, 10))
        self._gi = 0
        self._imu_next_s = 0.0
        self._imu_bias = [float(b) for b in sens.imu_bias_rad]
        if getattr(self, "_imu_table", None) is None:
            from mrlab.kinematics import displacement_from_mid, stroke_limits

            # the table spans the logged displacements from mid-stroke, +-half the stroke
            self._imu_table = ImuTable(displacement_from_mid(stroke_limits()[1]))
        self._sample: Sample = {k: 0.0 for k in MEASURED_SIGNALS}
        self._fill(r.t_s)

    def read(self, now_s: float, dt_s: float) -> Sample:
        r = self.robot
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
            self._noise = sens.rng.standard_normal((_NOISE_BLOCK, 10))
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
        if t_s + 1e-12 >= self._imu_next_s:
            qw, qx, qy, qz, th, ph = self._imu_table.pose(o[0][K.O_XS], o[1][K.O_XS])
            nz = sens.imu_noise_rad
            bias = self._imu_bias
            s["imu_qw"], s["imu_qx"], s["imu_qy"], s["imu_qz"] = qw, qx, qy, qz
            s["imu_theta"] = th + bias[0] + nz * g[8]
            s["imu_phi"] = ph + bias[1] + nz * g[9]
            self._imu_next_s = (math.floor(t_s * sens.imu_rate_hz + 1e-9) + 1) / sens.imu_rate_hz
