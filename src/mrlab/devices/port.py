"""The device adapter port: one lifecycle and one cyclic read/write for every robot
backend (simulator, serial rig, UDP real-time target), after ros2_control's hardware
interfaces. Time is always passed in (`now_s`, `dt_s`), never read from a clock, so the
same session loop drives a physics model and a rig, and tests replay exactly."""

from __future__ import annotations

import abc
import enum
from collections.abc import Mapping
from dataclasses import dataclass, field

from mrlab.constants import DEFAULT_RATE_HZ
from mrlab.errors import DeviceFault

# Flat signal names (schemas/topics.toml) a robot adapter's `read` may report, SI units.
MEASURED_SIGNALS: tuple[str, ...] = (
    "slave_q1", "slave_q2", "slave_z",
    "master_q1", "master_q2", "master_z",
    "motor_q1", "motor_q2", "motor_z",
    "line1", "line2", "line3",
    "imu_qw", "imu_qx", "imu_qy", "imu_qz", "imu_theta", "imu_phi",
    "needle_force", "needle_deflection", "master_force",
)  # fmt: skip

AXES: tuple[str, ...] = ("q1", "q2", "z")

# A sample: flat signal name -> SI value. A plain dict keeps the 1 kHz loop cheap.
Sample = dict[str, float]


class CommandMode(str, enum.Enum):
    """What an adapter's `write` can act on."""

    POSITION = "position"  # motor master servo position loop (cmd_q1, cmd_q2, cmd_z)
    PRESSURE = "pressure"  # motor master servo pressure loop (cmd_line1..3)
    HUMAN = "human"  # a simulated operator's human master (simulator only)


class State(str, enum.Enum):
    """Lifecycle states (ros2_control's primary states)."""

    UNCONFIGURED = "unconfigured"
    INACTIVE = "inactive"
    ACTIVE = "active"
    ERROR = "error"
    FINALIZED = "finalized"


@dataclass(frozen=True)
class Capabilities:
    """What an adapter declares: its axes, the signals it measures, the command modes it
    accepts, its nominal sample rate, and whether it is a simulation."""

    axes: tuple[str, ...] = AXES
    sensors: tuple[str, ...] = MEASURED_SIGNALS
    command_modes: frozenset[CommandMode] = frozenset({CommandMode.POSITION, CommandMode.PRESSURE})
    rate_hz: float = DEFAULT_RATE_HZ
    simulated: bool = False
    # Control-loop rates a session may run this adapter at (Hz). Below 100 Hz the slew
    # limiter's per-cycle step (velocity / rate: 1.5 mm on z) and the watchdog's reaction
    # grow past what the servos take smoothly; above 5 kHz the loop no longer keeps time.
    rate_range_hz: tuple[float, float] = (100.0, 5000.0)


@dataclass(slots=True)
class DeviceCommand:
    """One cycle's command to the motorized master (and, on the simulator, to the
    simulated operator). `pressure_loop` bit i puts axis i (q1, q2, z) in the pressure
    loop at `line{i+1}_pa`; otherwise the axis holds its position setpoint. `human_*`
    are the simulated human master's positions (NaN: the operator does not move it)."""

    q1_m: float = 0.0
    q2_m: float = 0.0
    z_m: float = 0.0
    line1_pa: float = 0.0
    line2_pa: float = 0.0
    line3_pa: float = 0.0
    pressure_loop: int = 0
    human_q1_m: float = float("nan")
    human_q2_m: float = float("nan")
    human_z_m: float = float("nan")
    human_force_n: float = float("nan")
    estop: bool = False

    def position(self, axis: int) -> float:
        return (self.q1_m, self.q2_m, self.z_m)[axis]


class DeviceAdapter(abc.ABC):
    """Base of every adapter. Subclasses implement the `_on_*` hooks and `read`/`write`;
    the public lifecycle methods move between `State`s and turn any vendor error raised
    by a hook into `DeviceFault` (the adapter then sits in ERROR)."""

    name: str = "device"

    def __init__(self) -> None:
        self.state = State.UNCONFIGURED
        self.capabilities = Capabilities()

    # lifecycle -------------------------------------------------------------------------
    def configure(self) -> None:
        self._transition((State.UNCONFIGURED, State.INACTIVE), State.INACTIVE, self._on_configure, "configure")

    def activate(self, now_s: float = 0.0) -> None:
        """Start cyclic exchange; raises DeviceFault if the device does not answer."""
        self._transition((State.INACTIVE,), State.ACTIVE, lambda: self._on_activate(now_s), "activate")

    def deactivate(self) -> None:
        if self.state is State.ACTIVE:
            self._transition((State.ACTIVE,), State.INACTIVE, self._on_deactivate, "deactivate")

    def shutdown(self) -> None:
        """Release every resource; safe to call from any state, more than once."""
        if self.state is State.FINALIZED:
            return
        try:
            if self.state is State.ACTIVE:
                self._on_deactivate()
            self._on_cleanup()
        except Exception as exc:
            self.state = State.FINALIZED
            raise DeviceFault(f"{self.name}: shutdown failed: {exc}", adapter=self.name) from exc
        self.state = State.FINALIZED

    def on_error(self, reason: str) -> None:
        """Enter ERROR (the engine calls this when a cyclic call faulted)."""
        self.state = State.ERROR
        self._on_error(reason)

    def _transition(self, allowed: tuple[State, ...], target: State, hook, what: str) -> None:
        if self.state not in allowed:
            raise DeviceFault(f"{self.name}: cannot {what} from state {self.state.value}", adapter=self.name)
        try:
            hook()
        except DeviceFault:
            self.state = State.ERROR
            raise
        except Exception as exc:
            self.state = State.ERROR
            raise DeviceFault(f"{self.name}: {what} failed: {exc}", adapter=self.name) from exc
        self.state = target

    # hooks ------------------------------------------------------------------------------
    def _on_configure(self) -> None: ...

    def _on_activate(self, now_s: float) -> None: ...

    def _on_deactivate(self) -> None: ...

    def _on_cleanup(self) -> None: ...

    def _on_error(self, reason: str) -> None: ...

    # cyclic -----------------------------------------------------------------------------
    @abc.abstractmethod
    def read(self, now_s: float, dt_s: float) -> Sample:
        """The latest measured signals (SI) at `now_s`; `dt_s` since the previous read."""

    @abc.abstractmethod
    def write(self, now_s: float, dt_s: float, command: DeviceCommand) -> None:
        """Send this cycle's command."""


class SensorInput(abc.ABC):
    """A secondary input (e.g. needle pose from the scanner) whose signals override the
    robot adapter's in each sample. Same lifecycle idea, read-only."""

    name: str = "input"
    signals: tuple[str, ...] = ()

    def start(self, now_s: float = 0.0) -> None: ...

    @abc.abstractmethod
    def poll(self, now_s: float) -> Mapping[str, float] | None:
        """New values since the last poll, or None."""

    def close(self) -> None: ...


@dataclass
class LinkStats:
    """Counters a framed link keeps: frames, CRC errors, resyncs, sequence gaps."""

    frames_rx: int = 0
    frames_tx: int = 0
    crc_errors: int = 0
    resync_bytes: int = 0
    seq_gaps: int = 0
    extra: dict[str, int] = field(default_factory=dict)
