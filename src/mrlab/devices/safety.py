"""Safety of a live session: command limits (stroke, velocity, pressure) that refuse an
operator command with a reason, a slew limiter that keeps every setpoint sent to the
device inside them cycle by cycle, and the operator heartbeat watchdog. Pure: time and
state are passed in."""

from __future__ import annotations

import math
from dataclasses import dataclass

from mrlab.errors import CommandRefused
from mrlab.units import MM_M, PSI_PA

AXES = ("q1", "q2", "z")

# Fault bits of ControllerState.fault (schemas/mrlab/controller.proto).
FAULT_LINE = (1 << 0, 1 << 1, 1 << 2)
FAULT_WATCHDOG = 1 << 3
FAULT_ESTOP = 1 << 4
FAULT_LIMIT = 1 << 5

# The operator heartbeat watchdog is on unless a session turns it off: after this long
# without a heartbeat (WebSocket, POST .../heartbeat, or the CLI's own) the session holds.
DEFAULT_HEARTBEAT_TIMEOUT_S = 2.0


@dataclass(frozen=True)
class Limits:
    """Command limits, SI, per axis (q1, q2, z).

    Strokes are +- from mid-stroke: the angulation rail is 10.8 cm (G2), so +-50 mm leaves
    4 mm at each end; the needle piston +-45 mm covers N1's +-40 mm. Pressure: 30 psi gauge.

    Velocity of the gross motion (`velocity_m_s`: operator targets, master trajectories,
    the slew limiter): 60 mm/s on the angulation axes, 150 mm/s on z (C1's human master
    pushes at 45 mm/s).

    The superposed part of a motor master reference (a protocol's motor column, C1's
    oscillation) is checked for the motion it makes, not for the speed of the reference:
    on an axis with `servo_bandwidth_hz` the motor master's position loop is a single pole
    at that bandwidth (N2: z12r -> z12 is 4 Hz), so a 20 Hz reference moves it at a fifth
    of the reference's speed. C1's oscillation (20 Hz, 6 mm reference: 754 mm/s) moves the
    insertion motor master +-1.2 mm at <= 151 mm/s; `superposed_velocity_m_s` bounds that
    motion at 300 mm/s on z, twice C1 (and the insertion servo's top speed in the
    simulator, sim/parameters.toml). An axis without a bandwidth (None: the angulation servos
    have velocity feed-forward, no attenuation) checks its superposed part like gross
    motion, through the slew limiter."""

    stroke_m: tuple[float, float, float] = (50 * MM_M, 50 * MM_M, 45 * MM_M)
    velocity_m_s: tuple[float, float, float] = (60 * MM_M, 60 * MM_M, 150 * MM_M)
    pressure_pa: float = 30 * PSI_PA
    servo_bandwidth_hz: tuple[float | None, float | None, float | None] = (None, None, 4.0)
    superposed_velocity_m_s: tuple[float, float, float] = (60 * MM_M, 60 * MM_M, 300 * MM_M)

    def __post_init__(self) -> None:
        for name in ("stroke_m", "velocity_m_s", "superposed_velocity_m_s"):
            v = getattr(self, name)
            if len(v) != 3 or not all(x > 0 and math.isfinite(x) for x in v):
                raise ValueError(f"{name} must be three positive finite values (q1, q2, z), got {v}")
        bw = self.servo_bandwidth_hz
        if len(bw) != 3 or not all(b is None or (b > 0 and math.isfinite(b)) for b in bw):
            raise ValueError(f"servo_bandwidth_hz must be three positive finite values or None (q1, q2, z), got {bw}")
        if not self.pressure_pa > 0:
            raise ValueError(f"pressure_pa must be > 0, got {self.pressure_pa}")

    def superposes(self, axis: int) -> bool:
        """Whether `axis`'s superposed part bypasses the slew limiter (checked through its servo)."""
        return self.servo_bandwidth_hz[axis] is not None


def check_target(limits: Limits, axis: int, position_m: float, speed_m_s: float | None) -> None:
    """CommandRefused (with the reason) if a position target or its speed is out of limits."""
    name = AXES[axis]
    if not math.isfinite(position_m):
        raise CommandRefused(f"{name} target {position_m!r} is not a finite number", axis=name, limit="stroke")
    if abs(position_m) > limits.stroke_m[axis]:
        raise CommandRefused(
            f"{name} target {position_m * 1e3:.2f} mm is outside the stroke limit +-{limits.stroke_m[axis] * 1e3:.1f} mm",
            axis=name, limit="stroke", value=position_m, threshold=limits.stroke_m[axis],
        )  # fmt: skip
    if speed_m_s is not None:
        if not (math.isfinite(speed_m_s) and speed_m_s > 0):
            raise CommandRefused(f"{name} speed {speed_m_s!r} must be a positive number", axis=name, limit="velocity")
        if speed_m_s > limits.velocity_m_s[axis]:
            raise CommandRefused(
                f"{name} speed {speed_m_s * 1e3:.1f} mm/s exceeds the velocity limit {limits.velocity_m_s[axis] * 1e3:.1f} mm/s",
                axis=name, limit="velocity", value=speed_m_s, threshold=limits.velocity_m_s[axis],
            )  # fmt: skip


def check_pressure(limits: Limits, line: int, pressure_pa: float) -> None:
    """CommandRefused if a pressure setpoint on line 1..3 is beyond the limit."""
    if not math.isfinite(pressure_pa) or abs(pressure_pa) > limits.pressure_pa:
        raise CommandRefused(
            f"line{line} pressure setpoint {pressure_pa / PSI_PA:.2f} psi exceeds the limit +-{limits.pressure_pa / PSI_PA:.1f} psi",
            line=line, limit="pressure", value=pressure_pa, threshold=limits.pressure_pa,
        )  # fmt: skip


def check_trajectory(limits: Limits, axis: int, t_s, position_m) -> None:
    """CommandRefused if a whole reference (a protocol's) leaves the stroke or exceeds the
    velocity limit anywhere; checked before a session starts, not mid-run."""
    import numpy as np  # deferred: start-up time (issue 19), loads numpy only when used

    t = np.asarray(t_s, dtype=np.float64)
    x = np.asarray(position_m, dtype=np.float64)
    if x.size == 0:
        return
    if not np.all(np.isfinite(x)):
        raise CommandRefused(f"{AXES[axis]} reference has non-finite values", axis=AXES[axis], limit="stroke")
    i = int(np.argmax(np.abs(x)))
    if abs(x[i]) > limits.stroke_m[axis]:
        raise CommandRefused(
            f"{AXES[axis]} reference reaches {x[i] * 1e3:.2f} mm at t = {t[i]:.3f} s, outside the stroke limit "
            f"+-{limits.stroke_m[axis] * 1e3:.1f} mm", axis=AXES[axis], limit="stroke",
        )  # fmt: skip
    if x.size > 1:
        v = np.abs(np.diff(x) / np.diff(t))
        j = int(np.argmax(v))
        # a step in a reference is executed by the slew limiter at the velocity limit, so
        # only a sustained ramp (two consecutive intervals) above the limit is refused
        sustained = np.minimum(v[:-1], v[1:]) if v.size > 1 else v
        if sustained.size and sustained.max() > limits.velocity_m_s[axis] * (1 + 1e-9):
            j = int(np.argmax(sustained))
            raise CommandRefused(
                f"{AXES[axis]} reference moves at {sustained[j] * 1e3:.1f} mm/s at t = {t[j]:.3f} s, above the "
                f"velocity limit {limits.velocity_m_s[axis] * 1e3:.1f} mm/s", axis=AXES[axis], limit="velocity",
            )  # fmt: skip


def servo_motion_speed(bandwidth_hz: float, t_s, position_m):
    """(speed, index): the fastest the motor master moves, per setpoint interval, following
    `position_m` (setpoints held between samples) through a single-pole position loop at
    `bandwidth_hz`, from rest at the first setpoint. Its speed is omega * (setpoint -
    position), largest at the start of each interval."""
    import numpy as np  # deferred: start-up time (issue 19), loads numpy only when used

    r = np.asarray(position_m, dtype=np.float64)
    t = np.asarray(t_s, dtype=np.float64)
    if r.size < 2:
        return 0.0, 0
    w = 2 * math.pi * bandwidth_hz
    decay = np.exp(-w * np.diff(t)).tolist()
    rs = r.tolist()
    y = rs[0]
    best, at = 0.0, 0
    for k in range(len(rs) - 1):
        e = rs[k] - y
        if abs(e) > best:
            best, at = abs(e), k
        y = rs[k] - e * decay[k]
    return w * best, at


def check_superposed(limits: Limits, axis: int, t_s, position_m) -> None:
    """CommandRefused if a superposed motor master reference (a protocol's motor column)
    leaves the stroke, or would move the motor master faster than the superposed-motion
    limit: through its position loop on an axis with a servo bandwidth (also if it is
    dropped at once, as a hold does: a step of its whole excursion), else as gross motion
    (`check_trajectory`). Checked before a session starts."""
    import numpy as np  # deferred: start-up time (issue 19), loads numpy only when used

    bw = limits.servo_bandwidth_hz[axis]
    if bw is None:
        check_trajectory(limits, axis, t_s, position_m)
        return
    x = np.asarray(position_m, dtype=np.float64)
    t = np.asarray(t_s, dtype=np.float64)
    if x.size == 0:
        return
    name = AXES[axis]
    if not np.all(np.isfinite(x)):
        raise CommandRefused(f"{name} superposed reference has non-finite values", axis=name, limit="stroke")
    i = int(np.argmax(np.abs(x)))
    if abs(x[i]) > limits.stroke_m[axis]:
        raise CommandRefused(
            f"{name} superposed reference reaches {x[i] * 1e3:.2f} mm at t = {t[i]:.3f} s, outside the stroke limit "
            f"+-{limits.stroke_m[axis] * 1e3:.1f} mm", axis=name, limit="stroke",
        )  # fmt: skip
    lim = limits.superposed_velocity_m_s[axis]
    v, j = servo_motion_speed(bw, t, x)
    drop = 2 * math.pi * bw * abs(x[i])
    if drop > v:
        v, j = drop, i
    if v > lim * (1 + 1e-9):
        raise CommandRefused(
            f"{name} superposed reference would move the motor master at {v * 1e3:.1f} mm/s at t = {t[j]:.3f} s "
            f"(through its {bw:g} Hz position loop), above the superposed-motion limit {lim * 1e3:.1f} mm/s",
            axis=name, limit="velocity", value=v, threshold=lim,
        )  # fmt: skip


def check_oscillation(limits: Limits, axis: int, amplitude_m: float, frequency_hz: float,
                      superposed_peak_m: float = 0.0) -> None:  # fmt: skip
    """CommandRefused if a sinusoidal oscillation superposed on `axis` (C1) would move the
    motor master faster than allowed: steadily (amplitude * 2 pi f * |H(f)| through the
    position loop), or when it is switched on or off at any phase together with the rest
    of the superposed part (`superposed_peak_m`): a step of both amplitudes. An axis
    without a servo bandwidth takes it as gross motion (amplitude * 2 pi f)."""
    if not frequency_hz:
        return
    name = AXES[axis]
    a = abs(amplitude_m)
    w = 2 * math.pi * frequency_hz
    bw = limits.servo_bandwidth_hz[axis]
    if bw is None:
        v, lim, how = a * w, limits.velocity_m_s[axis], "its velocity"
    else:
        steady = a * w / math.hypot(1.0, frequency_hz / bw)
        v = max(steady, 2 * math.pi * bw * (a + abs(superposed_peak_m)))
        lim, how = limits.superposed_velocity_m_s[axis], f"the motor master's motion through its {bw:g} Hz position loop"
    if v > lim * (1 + 1e-9):
        raise CommandRefused(
            f"{name} oscillation {a * 1e3:.2f} mm at {frequency_hz:g} Hz: {how} reaches {v * 1e3:.1f} mm/s, "
            f"above the limit {lim * 1e3:.1f} mm/s", axis=name, limit="velocity", value=v, threshold=lim,
        )  # fmt: skip


class SlewLimiter:
    """Moves each axis's setpoint toward its target by at most speed * dt per cycle and
    clamps it to the stroke: whatever the mode computes, the device never sees a step."""

    __slots__ = ("limits", "pos", "speed")

    def __init__(self, limits: Limits, start_m: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        self.limits = limits
        self.pos = list(start_m)
        self.speed = list(limits.velocity_m_s)

    def step(self, axis: int, target_m: float, dt_s: float) -> float:
        lim = self.limits.stroke_m[axis]
        if target_m > lim:
            target_m = lim
        elif target_m < -lim:
            target_m = -lim
        p = self.pos[axis]
        d = self.speed[axis] * dt_s
        if target_m > p + d:
            p += d
        elif target_m < p - d:
            p -= d
        else:
            p = target_m
        self.pos[axis] = p
        return p

    def reset(self, axis: int, position_m: float) -> None:
        self.pos[axis] = position_m


@dataclass(frozen=True)
class WatchdogPolicy:
    """Heartbeat watchdog: after `timeout_s` without a heartbeat the session holds (motors
    keep their position, commands are refused); after `stop_after_s` it stops. `action`
    'stop' stops at `timeout_s` directly. `timeout_s` None: no watchdog."""

    timeout_s: float | None = None
    action: str = "hold"
    stop_after_s: float | None = 5.0

    def __post_init__(self) -> None:
        if self.action not in ("hold", "stop"):
            raise ValueError(f"watchdog action must be 'hold' or 'stop', got {self.action!r}")
        if self.timeout_s is not None and not self.timeout_s > 0:
            raise ValueError(f"watchdog timeout_s must be > 0, got {self.timeout_s}")


class Watchdog:
    """State of the heartbeat watchdog: `check(now_s)` returns 'ok', 'hold' or 'stop'."""

    __slots__ = ("policy", "last_s", "state")

    def __init__(self, policy: WatchdogPolicy, now_s: float = 0.0) -> None:
        self.policy = policy
        self.last_s = now_s
        self.state = "ok"

    def beat(self, now_s: float) -> None:
        self.last_s = now_s
        if self.state == "hold":
            self.state = "ok"

    def check(self, now_s: float) -> str:
        p = self.policy
        if p.timeout_s is None or self.state == "stop":
            return self.state
        late = now_s - self.last_s
        if late > p.timeout_s:
            if p.action == "stop" or (p.stop_after_s is not None and late > p.stop_after_s):
                self.state = "stop"
            else:
                self.state = "hold"
        return self.state
