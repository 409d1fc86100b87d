"""The per-cycle control law of each mode: who drives each axis (the human master, the
motorized master, or both), the collaborative features (C1 assisted penetration, C2
fault-driven virtual fixture, C3 angle feedback compensation) and the setpoints that go
to the device. Pure: the engine passes time, the sample and the reference in. The control
laws themselves (C2 detector, C3 compensation) are `mrlab.sim.control`'s. A core module
(numpy + dataclasses): live sessions (`mrlab.session`) and the simulator's supervised runs
(`mrlab.sim.supervised`) run this same controller. The mode is any object with the fields
of `ModeSettings` (the session API's pydantic `ModeSpec` is one)."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mrlab.constants import FAULT_SIGMA_PA
from mrlab.devices import safety
from mrlab.devices.port import DeviceCommand, Sample
from mrlab.errors import CommandRefused
from mrlab.sim.control import AngleCompensation, PressureFaultMonitor
from mrlab.units import PSI_PA

NAN = float("nan")
DEFAULT_SPEED_M_S = 10e-3
MODE_CODES: dict[str, int] = {"manual": 0, "digital": 1, "hybrid": 2, "collaborative": 3}
AXIS_NAMES = ("q1", "q2", "z")


@dataclass(frozen=True)
class CollaborativeSettings:
    """Collaborative features (C1-C3), each off unless set; the defaults of the session
    API's `Collaborative` model too."""

    penetration_hz: float | None = None
    penetration_amplitude_m: float = 0.5e-3
    virtual_fixture: bool = False
    sigma_pa: float = FAULT_SIGMA_PA  # C2
    angle_feedback_at_s: float | None = None
    angle_gain_p: float = 0.4
    angle_gain_i_hz: float = 2.0
    angle_limit_rad: float = 0.2


def axis_sources(mode: str, sources: Mapping[str, str] | None) -> tuple[str, str, str]:
    """The driver of each axis (q1, q2, z) in a mode: human, motor or both."""
    if mode == "manual":
        return ("human", "human", "human")
    if mode == "digital":
        return ("motor", "motor", "motor")
    if mode == "collaborative":
        return ("both", "both", "both")
    s = sources or {}
    return (s.get("q1", "human"), s.get("q2", "human"), s.get("z", "human"))


@dataclass(frozen=True)
class ModeSettings:
    """A control mode as the controller reads it (`ModeSpec` without the API)."""

    mode: str = "digital"
    sources: Mapping[str, str] | None = None
    collaborative: CollaborativeSettings = field(default_factory=CollaborativeSettings)

    def axis_sources(self) -> tuple[str, str, str]:
        return axis_sources(self.mode, self.sources)


def natural_settings(proto: Any) -> ModeSettings:
    """The mode a protocol was designed for: collaborative with its supervision (C1-C3),
    else manual (the human master drives, on the simulator a simulated operator)."""
    if proto is None:
        return ModeSettings(mode="digital")
    sup = dict(proto.supervision)
    co = CollaborativeSettings()
    if proto.kind == "penetration":
        return ModeSettings(mode="collaborative")
    if proto.kind == "virtual_fixture" or "fault_sigma_pa" in sup:
        return ModeSettings(mode="collaborative", collaborative=CollaborativeSettings(
            virtual_fixture=True, sigma_pa=sup.get("fault_sigma_pa", co.sigma_pa)))  # fmt: skip
    if proto.kind == "angle_compensation" or sup.get("angle_feedback"):
        return ModeSettings(mode="collaborative", collaborative=CollaborativeSettings(
            angle_feedback_at_s=float(proto.params.get("feedback_on_s", 0.0)),
            angle_gain_p=sup.get("kp_theta", co.angle_gain_p), angle_gain_i_hz=sup.get("ki_theta", co.angle_gain_i_hz),
            angle_limit_rad=sup.get("limit_rad", co.angle_limit_rad)))  # fmt: skip
    return ModeSettings(mode="manual")


@dataclass
class Reference:
    """Reference inputs at the loop rate, index k = cycle: `master[i]` is the driving
    master's position on axis i (None: no reference, the operator's target rules),
    `assist[i]` what the motor master superposes in collaborative mode, `force` the
    simulated operator's push (N). `angles` (theta, phi) targets for C3 if the protocol
    has them; `switch_at_s` a protocol's own C3 switch time; `markers` (t_s, text, duration_s)."""

    n: int
    master: list[list[float] | None] = field(default_factory=lambda: [None, None, None])
    assist: list[list[float] | None] = field(default_factory=lambda: [None, None, None])
    force: list[float] | None = None
    angles: tuple[list[float], list[float]] | None = None
    switch_at_s: float | None = None
    markers: list[tuple[float, str, float]] = field(default_factory=list)
    setup_changes: list[tuple[float, str, float]] = field(default_factory=list)

    def at(self, series: list[float] | None, k: int) -> float:
        if series is None:
            return NAN
        return series[k if k < self.n else self.n - 1]


class ModeController:
    """Fills one `DeviceCommand` per cycle. Operator targets (`set_target`) are checked
    against the limits by the caller; here every setpoint passes the slew limiter, except
    the superposed part (a protocol's motor column, C1's oscillation) on an axis whose
    motor servo is a low-pass (`safety.Limits.superposes`): that part is added after the
    slew limiter, so a 20 Hz oscillation reaches the servo as it was checked
    (`safety.check_superposed`, `safety.check_oscillation`), not cut down to a triangle
    by the gross-motion rate; the sum is clamped to the stroke."""

    def __init__(self, spec: Any, limits: safety.Limits, reference: Reference, *, rate_hz: float,
                 emit: Callable[[str, str, str], None], kinematics=None, angle_rate_hz: float = 100.0) -> None:  # fmt: skip
        self.limits = limits
        self.ref = reference
        self.emit = emit
        self.kin = kinematics
        self.rate_hz = rate_hz
        self.angle_every = max(1, int(round(rate_hz / angle_rate_hz)))
        self.slew = safety.SlewLimiter(limits)
        self.superpose = tuple(limits.superposes(i) for i in range(3))
        self._sup = [0.0, 0.0, 0.0]  # last superposed part per axis (bypassing the slew limiter)
        self.target = [0.0, 0.0, 0.0]  # operator motor targets
        self.pressure_set = [0.0, 0.0, 0.0]
        self.pressure_loop = 0
        self.fault = 0
        self.fixture_latched = False
        self.angle_feedback = False
        self.af: AngleCompensation | None = None
        self.hold = False
        self.kr = 0  # reference index: advances only while not holding
        self._last_human = [NAN, NAN, NAN]
        self.apply(spec)

    def apply(self, spec: Any) -> None:
        """Switch mode (bumpless: setpoints continue from where they are)."""
        self.spec = spec
        self.sources = spec.axis_sources()
        self.mode_code = MODE_CODES[spec.mode]
        co = spec.collaborative
        self.collab = spec.mode == "collaborative"
        self.osc_hz = co.penetration_hz if self.collab and co.penetration_hz else 0.0
        self.osc_amp = co.penetration_amplitude_m
        if self.osc_hz:
            assist = self.ref.assist[2]
            safety.check_oscillation(self.limits, 2, self.osc_amp, self.osc_hz,
                                     max(map(abs, assist)) if assist else 0.0)  # fmt: skip
        self.fixture = self.collab and co.virtual_fixture
        self.sigma_pa = co.sigma_pa
        self.monitor = PressureFaultMonitor(co.sigma_pa)
        self.af_at_s = co.angle_feedback_at_s if self.collab else None
        if self.af_at_s is None and self.collab and self.ref.switch_at_s is not None:
            self.af_at_s = self.ref.switch_at_s
        if self.collab and (self.af_at_s is not None) and self.kin is None:
            raise ValueError("angle feedback compensation needs the kinematics module (mrlab.kinematics)")
        if self.kin is not None and self.af is None:
            self.af = AngleCompensation(self.kin, co.angle_gain_p, co.angle_gain_i_hz, co.angle_limit_rad)
        if not self.fixture and self.fixture_latched:
            self.clear_fault()

    def set_target(self, axis: int, position_m: float, speed_m_s: float | None) -> None:
        self.target[axis] = position_m
        self.slew.speed[axis] = speed_m_s or DEFAULT_SPEED_M_S

    def set_pressure(self, line: int, pressure_pa: float) -> None:
        self.pressure_set[line] = pressure_pa

    def set_angle_feedback(self, on: bool, t_s: float) -> None:
        if on and self.af is None:
            raise ValueError("angle feedback compensation needs the kinematics module (mrlab.kinematics)")
        if on != self.angle_feedback:
            self.angle_feedback = on
            if self.af is not None:
                self.af.reset()
            self.emit("mode", "info", f"angle feedback compensation {'on' if on else 'off'} at {t_s:.3f} s")

    def clear_fault(self) -> None:
        self.fixture_latched = False
        self.monitor.reset()
        self.fault &= ~(safety.FAULT_LINE[0] | safety.FAULT_LINE[1] | safety.FAULT_LINE[2])
        self.pressure_loop = 0
        self._resync = True

    _resync = False

    def step(self, k: int, t_s: float, dt_s: float, s: Sample, cmd: DeviceCommand, cycles: int = 1) -> None:
        """One cycle at index k (time t_s, dt_s since the last); `cycles` deadlines have
        passed since the last call (more than 1 after skipped deadlines): the reference
        advances with time, not with calls."""
        ref = self.ref
        if cycles > 1 and not self.hold:
            self.kr += cycles - 1  # deadlines skipped: the reference moves on with time
        kr = self.kr
        if self._resync:  # leaving a pressure loop: continue from where the motors are
            self._resync = False
            for i, name in enumerate(("motor_q1", "motor_q2", "motor_z")):
                v = s.get(name)
                if v is not None and math.isfinite(v):
                    v -= self._sup[i]  # the gross part: the superposed one is added on top
                    self.slew.reset(i, v)
                    self.target[i] = v
        # C2: fault-driven virtual fixture (the detector filters every reading)
        if self.fixture and not self.fixture_latched:
            p = (s.get("line1", 0.0), s.get("line2", 0.0), s.get("line3", 0.0))
            mask = self.monitor.update(p, dt_s if dt_s > 0 else 1.0 / self.rate_hz)
            if mask:
                sig = self.sigma_pa
                self.fixture_latched = True
                self.fault |= mask
                self.pressure_loop = 0b111
                i = (mask & -mask).bit_length() - 1
                self.emit("fault", "warning",
                          f"line{i + 1} |P| = {abs(self.monitor.filtered[i]) / PSI_PA:.2f} psi (filtered) > sigma = "
                          f"{sig / PSI_PA:.2f} psi at {t_s:.3f} s: motor servos to pressure loop at 0 gauge")  # fmt: skip
        # C3: switch angle feedback on at its time
        if self.af_at_s is not None and not self.angle_feedback and t_s >= self.af_at_s:
            self.set_angle_feedback(True, t_s)
            self.af_at_s = None
        # at the angle sensor's rate, half a period after the simulator's IMU update, so
        # the two heavier computations never fall in the same cycle
        if self.angle_feedback and self.af is not None and k % self.angle_every == self.angle_every // 2:
            q_ref = (self._intended(0, kr), self._intended(1, kr))
            angles = None if ref.angles is None else (ref.at(ref.angles[0], kr), ref.at(ref.angles[1], kr))
            self.af.update(self.angle_every / self.rate_hz, q_ref, angles,
                           s.get("imu_theta", NAN), s.get("imu_phi", NAN))  # fmt: skip
        human = [NAN, NAN, NAN]
        sup_now = self._sup
        for i in range(3):
            src = self.sources[i]
            master = ref.at(ref.master[i], kr)
            sup = 0.0  # held: the superposed part is dropped, the gross setpoint stays
            if self.hold:
                goal = self.slew.pos[i]
                human[i] = self._last_human[i]
            else:
                assist = ref.at(ref.assist[i], kr)
                sup = assist if assist == assist else 0.0  # NaN: no motor part
                if src == "motor":  # the motor master executes the master trajectory
                    goal = (master if master == master else 0.0) + self.target[i]
                else:  # human (or both): the human follows the reference, the motor adds
                    human[i] = master
                    goal = self.target[i]
                if src == "both":  # the collaborative features
                    if i == 2 and self.osc_hz:
                        sup += self.osc_amp * math.sin(2 * math.pi * self.osc_hz * t_s)
                    if i < 2 and self.angle_feedback and self.af is not None:
                        goal += self.af.dq[i]
            bypass = self.superpose[i]
            if not bypass:
                goal += sup
                sup = 0.0
            if self.pressure_loop >> i & 1:
                m = s.get(("motor_q1", "motor_q2", "motor_z")[i])
                if m is not None and math.isfinite(m):
                    self.slew.reset(i, m - sup)  # track the motor so leaving the loop is bumpless
                setpoint = self.slew.pos[i] + sup
            elif bypass:
                setpoint = self.slew.step(i, goal, dt_s) + sup
                lim = self.limits.stroke_m[i]
                if setpoint > lim:
                    setpoint = lim
                elif setpoint < -lim:
                    setpoint = -lim
            else:
                setpoint = self.slew.step(i, goal, dt_s)
            sup_now[i] = sup
            if i == 0:
                cmd.q1_m = setpoint
            elif i == 1:
                cmd.q2_m = setpoint
            else:
                cmd.z_m = setpoint
        self._last_human = human
        cmd.human_q1_m, cmd.human_q2_m, cmd.human_z_m = human
        cmd.human_force_n = NAN if self.hold else ref.at(ref.force, kr)
        if self.fixture_latched:
            cmd.line1_pa = cmd.line2_pa = cmd.line3_pa = 0.0
        else:
            cmd.line1_pa, cmd.line2_pa, cmd.line3_pa = self.pressure_set
        cmd.pressure_loop = self.pressure_loop
        if not self.hold:
            self.kr = kr + 1

    def _intended(self, i: int, kr: int) -> float:
        """The axis position the masters together intend (reference plus motor target)."""
        m = self.ref.at(self.ref.master[i], kr)
        base = m if m == m else 0.0
        if self.sources[i] == "motor":
            return base if m == m else self.target[i]
        return base + self.target[i]

    def finished(self) -> bool:
        return self.kr >= self.ref.n


def reference_from_protocol(proto, rate_hz: float, limits: safety.Limits, duration_s: float | None = None) -> Reference:
    """Sample a protocol's reference inputs (`mrlab.protocols.Protocol.reference`) at the
    loop rate into the engine's Reference: the human column is the driving master's
    trajectory (or the operator's push on force axes), the motor column what the motor
    master superposes. CommandRefused if a trajectory leaves the stroke or velocity limits
    (the motor column as superposed motion: `safety.check_superposed`)."""
    r = proto.reference(rate_hz)
    n = r.t_s.shape[0]
    if duration_s is not None:
        n = min(n, max(1, int(round(duration_s * rate_hz))))
    t = r.t_s[:n]
    ref = Reference(n=n)
    for i in range(3):
        if r.human_force[i]:
            if i != 2:
                raise CommandRefused(f"protocol {proto.name!r}: a force input is only supported on z", limit="protocol")
            ref.force = r.human[:n, i].tolist()
        else:
            safety.check_trajectory(limits, i, t, r.human[:n, i])
            ref.master[i] = r.human[:n, i].tolist()
        if np.any(r.motor_m[:n, i] != 0):
            safety.check_superposed(limits, i, t, r.motor_m[:n, i])
            ref.assist[i] = r.motor_m[:n, i].tolist()
    if np.any(r.pressure_loop[:n] != 0):
        raise CommandRefused(f"protocol {proto.name!r}: scheduled pressure loops are not supported live", limit="protocol")
    if r.angle_ref_rad is not None:
        ref.angles = (r.angle_ref_rad[:n, 0].tolist(), r.angle_ref_rad[:n, 1].tolist())
    ref.markers = [(m.t_s, m.text, m.duration_s) for m in r.markers if m.t_s <= t[-1]]
    ref.setup_changes = [(c.t_s, c.what, c.value) for c in r.setup_changes]
    return ref
