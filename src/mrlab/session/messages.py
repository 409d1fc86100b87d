"""Request and reply messages of the live-session service (pydantic, so the API routes
take and return them as they are). SI units; names carry the unit."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from mrlab.constants import DEFAULT_RATE_HZ
from mrlab.devices.modes import AXIS_NAMES, MODE_CODES, CollaborativeSettings, axis_sources
from mrlab.units import FT_M

_CO = CollaborativeSettings()  # the defaults, defined once in the core
__all__ = ["AXIS_NAMES", "MODE_CODES"]

# Every float a client sends must be finite: inf/NaN would pass `gt`/`le` checks as NaN does
# or overflow the loop's arithmetic (1 / rate_hz, duration_s * rate_hz).
STRICT = ConfigDict(extra="forbid", allow_inf_nan=False)
MAX_DURATION_S = 24 * 3600.0  # one session is at most a day of recording
MIN_RATE_HZ, MAX_RATE_HZ = 1.0, 5000.0  # what the model accepts; the adapter narrows it (rate_range_hz)

ModeName = Literal["manual", "digital", "hybrid", "collaborative"]
Source = Literal["human", "motor", "both"]


# the loop's SCHED_FIFO priority when a request names none: below the kernel's threaded
# IRQ handlers (SCHED_FIFO 50), so device interrupts still preempt the loop
DEFAULT_REALTIME_PRIORITY = 40

class Collaborative(BaseModel):
    """Collaborative features (C1-C3); each off unless set."""

    model_config = STRICT

    penetration_hz: float | None = Field(None, ge=0, le=50, description="C1: motor oscillation frequency on z (Hz).")
    penetration_amplitude_m: float = Field(_CO.penetration_amplitude_m, gt=0, le=5e-3, description="C1: oscillation amplitude (m).")
    virtual_fixture: bool = Field(False, description="C2: |P| > sigma switches motor servos to 0-gauge pressure loop.")
    sigma_pa: float = Field(_CO.sigma_pa, gt=0, description="C2: fault threshold (Pa), 3 psi.")
    angle_feedback_at_s: float | None = Field(
        None, ge=0, description="C3: switch angle feedback compensation on at this session time (s)."
    )
    angle_gain_p: float = Field(_CO.angle_gain_p, ge=0, description="C3: proportional gain of the angle-domain PI (1).")
    angle_gain_i_hz: float = Field(_CO.angle_gain_i_hz, ge=0, description="C3: integral gain of the angle-domain PI (1/s).")
    angle_limit_rad: float = Field(_CO.angle_limit_rad, gt=0, le=0.5, description="C3: clamp of the angle correction (rad).")


class ModeSpec(BaseModel):
    """A control mode. `sources` (hybrid) gives each axis's driver; collaborative drives
    every axis from both masters."""

    model_config = STRICT

    mode: ModeName = "digital"
    sources: dict[str, Source] | None = Field(None, description="hybrid: {'q1': 'motor', 'q2': 'human', 'z': 'human'}")
    # model_validate({}) is Collaborative(): mypy, without pydantic's plugin, reads Field(None, ...) as no default
    collaborative: Collaborative = Field(default_factory=lambda: Collaborative.model_validate({}))

    @model_validator(mode="after")
    def _sources(self) -> ModeSpec:
        if self.mode == "hybrid":
            if not self.sources:
                raise ValueError("hybrid mode needs sources: one of human/motor per axis q1, q2, z")
            bad = set(self.sources) - set(AXIS_NAMES)
            if bad:
                raise ValueError(f"sources names unknown axes {sorted(bad)}; axes are q1, q2, z")
        return self

    def axis_sources(self) -> tuple[str, str, str]:
        """The driver of each axis (q1, q2, z) in this mode."""
        return axis_sources(self.mode, self.sources)


class SessionRequest(BaseModel):
    """POST /api/v1/sessions body. `protocol` None: a manual session driven by commands."""

    model_config = STRICT

    adapter: str = Field("sim", description="'sim', 'serial:/dev/ttyUSB0', 'udp:HOST:PORT'.")
    mode: ModeSpec | None = Field(None, description="None: the protocol's own mode (digital without a protocol).")
    protocol: str | None = Field(None, description="Protocol name (mrlab.protocols); None = manual commands.")
    protocol_options: dict[str, float] = Field(default_factory=dict)
    allow_sim_fallback: bool = False
    rate_hz: float = Field(DEFAULT_RATE_HZ, ge=MIN_RATE_HZ, le=MAX_RATE_HZ, description=(
        "Control loop rate (Hz); must also lie in the adapter's range (Capabilities.rate_range_hz)."))
    duration_s: float | None = Field(None, gt=0, le=MAX_DURATION_S,
                                     description="Stop after this; default the protocol's duration.")
    tubing_length_m: float = Field(6.1, ge=15 * FT_M, le=45 * FT_M, description="G4: 15-45 ft (simulator).")
    seed: int = Field(0, ge=0, le=2**32 - 1, description="Simulator noise seed.")
    igtl: str | None = Field(None, max_length=300, description="Needle pose input 'HOST:PORT[/DEVICE]' (OpenIGTLink).")
    heartbeat_timeout_s: float | None = Field(None, ge=0, le=60, description=(
        "Watchdog: hold after this long without an operator heartbeat. None = the service default "
        "(Settings.session_heartbeat_timeout_s, 2 s); 0 = no watchdog for this session."))
    watchdog_action: Literal["hold", "stop"] = "hold"
    watchdog_stop_after_s: float | None = Field(5.0, gt=0, le=3600)
    rerun_url: str | None = Field(None, description="Stream live to a Rerun viewer (gRPC URL), off the loop thread.")
    realtime_priority: int | None = Field(
        None, ge=0, le=99, description=(
            "Run the loop thread SCHED_FIFO at this priority (needs CAP_SYS_NICE or RLIMIT_RTPRIO). None = "
            f"SCHED_FIFO at {DEFAULT_REALTIME_PRIORITY} when the process may, else normal scheduling; "
            "0 = normal scheduling."))
    metadata: dict[str, str] = Field(default_factory=dict, description="Run metadata (runmeta.META_KEYS).")
    operator: str | None = None

    def resolved_mode(self) -> ModeSpec:
        """`mode` once SessionManager.start has filled it in (the protocol's own mode)."""
        if self.mode is None:
            raise ValueError("the session request's mode is not resolved yet (SessionManager.start fills it in)")
        return self.mode

    @field_validator("adapter")
    @classmethod
    def _adapter(cls, v: str) -> str:
        parse_adapter(v)
        return v

    @field_validator("igtl")
    @classmethod
    def _igtl(cls, v: str | None) -> str | None:
        if v is not None:
            parse_igtl(v)
        return v


def _port(text: str, what: str, spec: str) -> int:
    if not text.isdigit() or not 0 < int(text) < 65536:
        raise ValueError(f"{what} {spec!r}: port must be 1..65535, got {text!r}")
    return int(text)


def parse_adapter(spec: str) -> tuple[str, str, int | None]:
    """'sim' | 'serial:PORT[@BAUD]' | 'udp:HOST:PORT' -> (kind, port or host, baud or port);
    ValueError naming what is wrong."""
    kind, sep, rest = spec.partition(":")
    if kind == "sim" and not sep:
        return "sim", "", None
    if kind == "serial" and rest:
        port, at, baud = rest.partition("@")
        if not port or (at and not (baud.isdigit() and 0 < int(baud) <= 10_000_000)):
            raise ValueError(f"adapter {spec!r}: expected 'serial:PORT[@BAUD]' with BAUD 1..10000000")
        return "serial", port, int(baud) if at else None
    if kind == "udp" and rest:
        host, _, port = rest.rpartition(":")
        if not host:
            raise ValueError(f"adapter {spec!r}: expected 'udp:HOST:PORT'")
        return "udp", host, _port(port, "adapter", spec)
    raise ValueError(f"adapter must be 'sim', 'serial:PORT[@BAUD]' or 'udp:HOST:PORT', got {spec!r}")


def parse_igtl(spec: str) -> tuple[str, int, str]:
    """'HOST:PORT[/DEVICE]' -> (host, port, device name); ValueError naming what is wrong."""
    where, _, device = spec.partition("/")
    host, _, port = where.rpartition(":")
    if not host:
        raise ValueError(f"igtl {spec!r}: expected 'HOST:PORT[/DEVICE]'")
    return host, _port(port, "igtl", spec), device or "Needle"


class Command(BaseModel):
    """An operator command: motor master position targets (m) reached at `speed_m_s`,
    and/or pressure setpoints (Pa) for axes in the pressure loop. Omitted fields keep
    their current value."""

    model_config = STRICT

    q1_m: float | None = None
    q2_m: float | None = None
    z_m: float | None = None
    speed_m_s: float | None = Field(None, description="Move speed; default 10 mm/s.")
    line1_pa: float | None = None
    line2_pa: float | None = None
    line3_pa: float | None = None
    # finite (STRICT); magnitudes are judged against safety.Limits, which refuses with the reason
    angle_feedback: bool | None = Field(None, description="C3: switch angle feedback on/off now.")
    clear_fault: bool = Field(False, description="C2: leave the virtual fixture's pressure loop.")


class LoopFigures(BaseModel):
    cycles: int
    rate_hz: float
    late_p50_s: float
    late_p99_s: float
    late_max_s: float
    work_p99_s: float
    overruns: int
    skipped: int


class SessionInfo(BaseModel):
    """What the service says about a session."""

    id: str
    status: Literal["starting", "running", "holding", "stopped", "estopped", "failed"]
    adapter: str
    simulated: bool
    fallback_reason: str | None = None
    mode: ModeSpec
    protocol: str | None
    rate_hz: float
    started_at_ns: int
    elapsed_s: float
    duration_s: float | None
    fault: int
    loop: LoopFigures
    mcap_path: str
    events: int
    stop_reason: str | None = None
    heartbeat_timeout_s: float | None = Field(None, description="The session's watchdog timeout; None = no watchdog.")
