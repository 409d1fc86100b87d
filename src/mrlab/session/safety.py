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


@dataclass(frozen=True)
class Limits:
    """Command limits, SI. Strokes are +- from mid-stroke: the angulation rail is 10.8 cm
    (G2), so +-50 mm leaves 4 mm at each end; the needle piston +-45 mm covers N1's
    +-40 mm. Velocity: 60 mm/s on the angulation axes; 150 mm/s on z carries C1's 20 Hz,
    0.8 mm oscillation (peak 100 mm/s). Pressure: 30 psi gauge."""

    stroke_m: tuple[float, float, float] = (50 * MM_M, 50 * MM_M, 45 * MM_M)
    velocity_m_s: tuple[float, float, float] = (60 * MM_M, 60 * MM_M, 150 * MM_M)
    pressure_pa: float = 30 * PSI_PA

    def __post_init__(self) -> None:
        for name in ("stroke_m", "velocity_m_s"):
            v = getattr(self, name)
            if len(v) != 3 or not all(x > 0 and math.isfinite(x) for x in v):
                raise ValueError(f"{name} must be three positive finite values (q1, q2, z), got {v}")
        if not self.pressure_pa > 0:
            raise ValueError(f"pressure_pa must be > 0, got {self.pressure_pa}")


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
    import numpy as np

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
