"""The live-session service the API routes and the CLI call: start sessions (choosing
the adapter, falling back to the simulator only where allowed), find them, command them,
stream them, stop them; recover files that a killed process left behind."""

from __future__ import annotations

import builtins
import gc
import secrets
import sys
import threading
import time
from collections.abc import AsyncIterator
from pathlib import Path

from mrlab.devices import safety
from mrlab.devices.igtl import IgtlPoseInput
from mrlab.devices.port import DeviceAdapter, SensorInput
from mrlab.devices.serial_link import SerialAdapter
from mrlab.devices.sim_adapter import SimAdapter, operator_centre, operator_follows, operator_lead
from mrlab.devices.udp_link import UdpAdapter
from mrlab.errors import CommandRefused, Conflict, DeviceFault, InvalidRequest, MrlabError, NotFound
from mrlab.kinds import KINDS
from mrlab.session.live import rerun_sink
from mrlab.session.loop import OnFinished, Session
from mrlab.session.messages import Command, ModeSpec, SessionInfo, SessionRequest, parse_adapter, parse_igtl
from mrlab.session.realtime import DEFAULT_RT, RtOptions
from mrlab.session.recorder import RecoveredSession, recover_orphans, write_sidecar
from mrlab.session.reference import build_reference, natural_mode
from mrlab.sim.fktable import fk_table


def make_adapter(spec: str, request: SessionRequest, proto=None, reference=None) -> DeviceAdapter:
    """'sim' | 'serial:PORT[@BAUD]' | 'udp:HOST:PORT' -> an unconfigured adapter. The
    simulator gets the protocol's bench setup (loads) and its timed setup changes."""
    try:
        kind, where, num = parse_adapter(spec)
    except ValueError as err:
        raise InvalidRequest(str(err), field="adapter") from None
    if kind == "sim":

        return SimAdapter(tubing_length_m=request.tubing_length_m, seed=request.seed,
                          setup=dict(proto.setup) if proto is not None and proto.setup else None,
                          setup_changes=reference.setup_changes if reference is not None else (),
                          operator=operator_follows(reference), operator_centre_m=operator_centre(proto),
                          operator_lead_s=operator_lead(proto))  # fmt: skip
    if kind == "serial":

        return SerialAdapter(where, baudrate=num) if num else SerialAdapter(where)

    assert num is not None  # parse_adapter gives 'udp:HOST:PORT' its port
    return UdpAdapter(where, num)


def make_pose_input(spec: str) -> SensorInput:
    """'HOST:PORT[/DEVICE]' -> an OpenIGTLink needle pose input."""

    try:
        host, port, device = parse_igtl(spec)
    except ValueError as err:
        raise InvalidRequest(str(err), field="igtl") from None
    return IgtlPoseInput(host, port, device_name=device)


def check_rate(adapter: DeviceAdapter, rate_hz: float) -> None:
    """InvalidRequest naming `rate_hz` unless the adapter runs a loop at that rate."""
    lo, hi = adapter.capabilities.rate_range_hz
    if not lo <= rate_hz <= hi:
        raise InvalidRequest(f"{rate_hz:g} Hz is outside the {adapter.name} adapter's loop rates {lo:g}-{hi:g} Hz",
                             field="rate_hz")


def _kinematics():
    """The kinematics the C3 compensation needs (forward angles and Jacobian): the FK table."""

    return fk_table()


class SessionManager:
    """All live sessions of this process. `runs_dir/sessions/` holds their files;
    `on_finished(session_id, mcap_path, metadata)` is called (from the session's thread)
    once each finished file is in place. `max_active`: sessions at once (one robot)."""

    def __init__(self, runs_dir: Path, on_finished: OnFinished | None = None, *, limits: safety.Limits | None = None,
                 max_active: int = 1, flush_s: float = 0.5, tune_gil: bool = True,
                 heartbeat_timeout_s: float | None = safety.DEFAULT_HEARTBEAT_TIMEOUT_S,
                 rt: RtOptions = DEFAULT_RT) -> None:  # fmt: skip
        if heartbeat_timeout_s is not None and not heartbeat_timeout_s >= 0:
            raise ValueError(f"heartbeat_timeout_s must be >= 0 or None, got {heartbeat_timeout_s}")
        self.heartbeat_timeout_s = heartbeat_timeout_s or None  # sessions' default watchdog; None/0 = off
        self.sessions_dir = Path(runs_dir) / "sessions"
        self.sessions_dir.mkdir(parents=True, exist_ok=True)
        self.on_finished = on_finished
        self.limits = limits or safety.Limits()
        self.max_active = max_active
        self.flush_s = flush_s
        self.tune_gil = tune_gil
        self.rt = rt  # what a real-time session's loop takes besides SCHED_FIFO (session/realtime.py)
        self._sessions: dict[str, Session] = {}
        self._lock = threading.Lock()

    # ------------------------------------------------------------------ lifecycle
    def start(self, request: SessionRequest, *, sinks: tuple = ()) -> SessionInfo:
        """Open the adapter, activate it (fallback to the simulator if it does not answer
        and the request allows it), check the protocol against the limits, start the loop.
        DeviceFault if the device fails and no fallback; CommandRefused if the protocol
        leaves the limits; InvalidRequest (naming the field) for a request this adapter or
        protocol cannot run; Conflict if a session is already running. `sinks`: extra
        callables(t_ns, values) fed every recorded block from the recorder thread. A request
        without `heartbeat_timeout_s` gets the manager's default watchdog (0 turns it off)."""
        if request.heartbeat_timeout_s is None:
            request = request.model_copy(update={"heartbeat_timeout_s": self.heartbeat_timeout_s or 0.0})
        with self._lock:
            active = [s for s in self._sessions.values() if not s.ended]
            if len(active) >= self.max_active:
                raise Conflict(f"session {active[0].id} is running; stop it first", session_id=active[0].id)
            sid = time.strftime("%Y%m%dT%H%M%S") + "-" + secrets.token_hex(3)
            reference, proto = build_reference(request, self.limits)
            if request.mode is None:
                request = request.model_copy(update={"mode": natural_mode(proto)})
            adapter, simulated, reason = self._activate(request, proto, reference)
            pose = None
            try:
                if request.igtl:
                    pose = make_pose_input(request.igtl)
                    try:
                        pose.start(0.0)
                    except MrlabError:
                        raise
                    except Exception as exc:
                        raise DeviceFault(f"igtl {request.igtl}: {exc}", adapter="igtl") from exc
                meta = self._metadata(request, simulated, adapter)
                session = Session(sid, request, adapter, simulated=simulated, fallback_reason=reason,
                                  sessions_dir=self.sessions_dir, reference=reference, limits=self.limits,
                                  metadata=meta, kinematics=_kinematics(), pose_input=pose,
                                  on_finished=self.on_finished, flush_s=self.flush_s, rt=self.rt)  # fmt: skip
            except BaseException:
                adapter.shutdown()
                if pose is not None:
                    pose.close()
                raise
            write_sidecar(self.sessions_dir / f"{sid}.session.json",
                          {"id": sid, "request": request.model_dump(mode="json"), "metadata": meta,
                           "status": "running"})  # fmt: skip
            if request.rerun_url:

                try:
                    session.recorder.sinks.append(rerun_sink(request.rerun_url, sid, session.signals, kind=meta["kind"],
                                                               t0_ns=session.started_at_ns))
                except Exception as exc:
                    session._emit("stream", "warning", f"Rerun viewer at {request.rerun_url} unavailable: {exc}")
            session.recorder.sinks.extend(sinks)
            if reason:
                session._emit("fallback", "warning", reason)
            if self.tune_gil:
                # The loop thread must get the GIL back within a fraction of a cycle: the
                # default 5 ms switch interval would let any other thread delay a cycle by 5;
                # at 1 kHz this asks for 50 us.
                sys.setswitchinterval(min(sys.getswitchinterval(), 0.05 / request.rate_hz))
                # A full (gen 2) collection holds the GIL for its whole pass over every live
                # container (10-40 ms with numpy, pydantic, rerun and a protocol loaded):
                # move what exists now to the permanent generation so passes stay short.
                gc.collect()
                gc.freeze()
            self._sessions[sid] = session
            session.start()
            return session.info()

    def _activate(self, request: SessionRequest, proto, reference) -> tuple[DeviceAdapter, bool, str | None]:
        adapter = make_adapter(request.adapter, request, proto, reference)
        check_rate(adapter, request.rate_hz)
        try:
            adapter.configure()
            adapter.activate(0.0)
            return adapter, adapter.capabilities.simulated, None
        except DeviceFault as err:
            adapter.shutdown()
            if not request.allow_sim_fallback or request.adapter == "sim":
                raise
            sim = make_adapter("sim", request, proto, reference)
            check_rate(sim, request.rate_hz)
            sim.configure()
            sim.activate(0.0)
            return sim, True, f"adapter {request.adapter} did not answer ({err.detail}); running on the simulator"

    @staticmethod
    def _metadata(request: SessionRequest, simulated: bool, adapter: DeviceAdapter) -> dict[str, str]:
        meta = {str(k): str(v) for k, v in request.metadata.items()}
        meta.setdefault("kind", _kind_of(request))
        meta["simulated"] = "true" if simulated else "false"
        if simulated:
            meta.setdefault("rig", "sim")  # as simulated runs are catalogued (Services.simulate)
        meta["adapter"] = adapter.name
        meta["mode"] = request.resolved_mode().mode
        meta["tubing_length_m"] = meta.get("tubing_length_m", str(request.tubing_length_m))
        meta.setdefault("fluid", "water")
        meta["rate_hz"] = str(request.rate_hz)
        if request.protocol:
            meta["protocol"] = request.protocol
        if request.operator:
            meta["operator"] = request.operator
        meta["source"] = "session"
        return meta

    # ------------------------------------------------------------------ per session
    def get(self, session_id: str) -> SessionInfo:
        return self._get(session_id).info()

    def list(self) -> list[SessionInfo]:
        return [s.info() for s in self._sessions.values()]

    def set_mode(self, session_id: str, mode: ModeSpec) -> SessionInfo:
        s = self._get(session_id)
        try:
            s.set_mode(mode)
        except ValueError as err:
            raise CommandRefused(str(err), limit="mode") from err
        return s.info()

    def command(self, session_id: str, command: Command) -> None:
        self._get(session_id).command(command)

    def scheduling(self, session_id: str) -> str | None:
        """What scheduling the loop thread got (its `realtime` event's text: SCHED_FIFO
        and the priority, or why not), None before the loop has started."""
        for e in list(self._get(session_id).events):
            if e.kind in ("realtime", "realtime_unavailable"):
                return e.text
        return None

    def heartbeat(self, session_id: str) -> None:
        self._get(session_id).heartbeat()

    def stop(self, session_id: str, *, wait_s: float | None = 10.0) -> SessionInfo:
        s = self._get(session_id)
        s.stop()
        if wait_s:
            s.wait(wait_s)
        return s.info()

    def estop(self, session_id: str, *, wait_s: float | None = 10.0) -> SessionInfo:
        s = self._get(session_id)
        s.estop()
        if wait_s:
            s.wait(wait_s)
        return s.info()

    def wait(self, session_id: str, timeout_s: float | None = None) -> SessionInfo:
        s = self._get(session_id)
        s.wait(timeout_s)
        return s.info()

    def join(self, session_id: str, timeout_s: float | None = None) -> bool:
        """Block until the session has ended and `on_finished` has returned; True if so."""
        return self._get(session_id).join(timeout_s)

    def stream(self, session_id: str, *, rate_hz: float = 20.0, points_hz: float = 100.0) -> AsyncIterator[dict]:
        """Async iterator of live messages (see `Session.stream`) for the WebSocket."""
        return self._get(session_id).stream(rate_hz=rate_hz, points_hz=points_hz)

    def recover_orphans(self) -> builtins.list[RecoveredSession]:  # `list` here is the method above
        """Restore `.mcap.partial` files of sessions not running here (call at start-up)."""
        active = {sid for sid, s in self._sessions.items() if not s.ended}
        return recover_orphans(self.sessions_dir, active)

    def shutdown(self, wait_s: float = 10.0) -> None:
        """Stop every running session (service shutdown)."""
        for s in list(self._sessions.values()):
            if not s.ended:
                try:
                    s.stop("service shutdown")
                except Conflict:
                    pass
                s.wait(wait_s)

    def _get(self, session_id: str) -> Session:
        s = self._sessions.get(session_id)
        if s is None:
            raise NotFound(f"no session {session_id!r}", session_id=session_id)
        return s


def _kind_of(request: SessionRequest) -> str:
    if request.protocol and request.protocol in KINDS:
        return request.protocol
    mode = request.resolved_mode()
    co = mode.collaborative
    if mode.mode == "collaborative":
        if co.penetration_hz:
            return "penetration"
        if co.virtual_fixture:
            return "virtual_fixture"
        if co.angle_feedback_at_s is not None:
            return "angle_compensation"
    return "free"
