"""One live session: the control loop thread (read, mode law, safety, write, ring
buffer push; nothing else), fed by commands queued from other threads, recorded by the
`Recorder` thread and streamed to subscribers. Stops on its duration, on the end of its
protocol, on request, e-stop, the watchdog, or a device fault; then finishes the MCAP and
calls `on_finished(session_id, mcap_path, metadata)`."""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
import os
import queue
import threading
import time
from collections.abc import AsyncIterator, Callable
from pathlib import Path

from mrlab import topic_names
from mrlab.devices import safety
from mrlab.devices.modes import ModeController, Reference
from mrlab.devices.port import DeviceAdapter, DeviceCommand, SensorInput
from mrlab.errors import CommandRefused, Conflict, DeviceFault
from mrlab.schemas import registry
from mrlab.session import realtime
from mrlab.session.helpers_rt import helpers_fifo, normal
from mrlab.session.messages import (
    DEFAULT_REALTIME_PRIORITY,
    Command,
    LoopFigures,
    ModeSpec,
    SessionInfo,
    SessionRequest,
)
from mrlab.session.realtime import DEFAULT_RT, RtOptions
from mrlab.session.recorder import COLUMNS, EventRecord, Recorder, SampleRing
from mrlab.session.ticker import Ticker

log = logging.getLogger(__name__)
NAN = float("nan")
OnFinished = Callable[[str, Path, dict[str, str]], object]  # (session id, MCAP, metadata); what it returns is unused


class Session:
    """A running session. Public methods are thread-safe; they validate and queue, the
    loop applies. Time inside is the session clock: seconds since the loop started."""

    def __init__(self, sid: str, request: SessionRequest, adapter: DeviceAdapter, *, simulated: bool,
                 fallback_reason: str | None, sessions_dir: Path, reference: Reference,
                 limits: safety.Limits, metadata: dict[str, str], kinematics=None,
                 pose_input: SensorInput | None = None, on_finished: OnFinished | None = None,
                 flush_s: float = 0.5, rt: RtOptions = DEFAULT_RT) -> None:  # fmt: skip
        self.id = sid
        self.request = request
        self.adapter = adapter
        self.simulated = simulated
        self.fallback_reason = fallback_reason
        self.limits = limits
        self.reference = reference
        self.pose_input = pose_input
        self.on_finished = on_finished
        self.rate_hz = request.rate_hz
        self.dt_s = 1.0 / self.rate_hz
        dur = request.duration_s
        if dur is None and request.protocol is not None:
            dur = reference.n / self.rate_hz
        self.duration_s = dur
        self.n_cycles = None if dur is None else int(round(dur * self.rate_hz))
        self.status = "starting"
        self.stop_reason: str | None = None
        self.events: list[EventRecord] = []
        self.ring = SampleRing()
        self._wake = threading.Event()  # cuts the loop's wait for its next deadline short (stop, e-stop)
        self._io = threading.Lock()  # one cycle's read..write, or an e-stop written from a request thread
        self._cmd: DeviceCommand | None = None  # the loop's command (an e-stop sends it with the e-stop flag)
        self.ticker = Ticker(self.rate_hz, wake=self._wake)
        self.mode = request.resolved_mode()
        self.controller = ModeController(request.mode, limits, reference, rate_hz=self.rate_hz,
                                         emit=self._emit, kinematics=kinematics)  # fmt: skip
        self.watchdog = safety.Watchdog(
            safety.WatchdogPolicy(request.heartbeat_timeout_s or None, request.watchdog_action,
                                  request.watchdog_stop_after_s)
        )
        # Provisional: the loop sets it to the wall time of its first sample when it starts
        # (the file's clock epoch and every stamp count from there, not from this moment).
        self.started_at_ns = time.time_ns()
        self._t0_perf = 0
        self._inbox: queue.SimpleQueue = queue.SimpleQueue()
        self._stop = threading.Event()
        self._estop = threading.Event()
        self._finished = threading.Event()
        self.sessions_dir = Path(sessions_dir)
        self.partial_path = self.sessions_dir / f"{sid}.mcap.partial"
        self.mcap_path = self.sessions_dir / f"{sid}.mcap"
        self.metadata = dict(metadata)
        sensors = set(adapter.capabilities.sensors) | (set(pose_input.signals) if pose_input else set())

        reg = registry()
        topics = {reg.signals[s][0].topic for s in sensors} | {topic_names.COMMANDS_SETPOINTS, topic_names.CONTROLLER_STATE}
        self.signals = tuple(c for c in COLUMNS if reg.signals[c][0].topic in topics)
        self.recorder = Recorder(self.partial_path, self.ring, self.events, self.metadata, flush_s=flush_s,
                                 topics=topics)  # fmt: skip
        self._thread = threading.Thread(target=self._run, name=f"session-{sid}", daemon=True)
        self.final_metadata: dict[str, str] = {}
        self.rt = rt if request.realtime_priority != 0 else RtOptions(affinity=False, mlock=False, gc=False)
        self._loop_cpu = realtime.loop_cpu() if self.rt.affinity else None
        self._gc = realtime.GcPause()
        self._locked = False
        self._lock_text = ""  # what mlockall gave, in words (Session.start)
        self._mask: set[int] = set()  # the loop thread's cores before it took its own
        self.recorder.setup = self._helper_thread  # the recorder's thread, whoever starts the session

    # ---------------------------------------------------------------- control (any thread)
    def start(self) -> None:
        if self.rt.mlock:  # process-wide, here rather than in the loop: the loop starts at once (tens of ms)
            self._lock_text = realtime.lock_memory()
            self._locked = self._lock_text == realtime.LOCKED
        self.recorder.start()
        self._thread.start()

    def now_s(self) -> float:
        return (time.perf_counter_ns() - self._t0_perf) * 1e-9 if self._t0_perf else 0.0

    def heartbeat(self) -> None:
        self._check_live()
        self.watchdog.beat(self.now_s())

    def command(self, cmd: Command) -> None:
        """Validate against the limits (CommandRefused with the reason, logged as an event),
        then queue for the loop."""
        self._check_live()
        try:
            if self.watchdog.state == "hold":
                raise CommandRefused("session is holding: the operator heartbeat is late", limit="watchdog")
            targets = [(i, v) for i, v in enumerate((cmd.q1_m, cmd.q2_m, cmd.z_m)) if v is not None]
            for i, v in targets:
                safety.check_target(self.limits, i, v, cmd.speed_m_s)
            if cmd.speed_m_s is not None and not targets:
                safety.check_target(self.limits, 0, 0.0, cmd.speed_m_s)
            pressures = [(i, v) for i, v in enumerate((cmd.line1_pa, cmd.line2_pa, cmd.line3_pa)) if v is not None]
            for i, v in pressures:
                safety.check_pressure(self.limits, i + 1, v)
            if cmd.angle_feedback and self.controller.af is None:
                raise CommandRefused("angle feedback compensation needs mrlab.kinematics", limit="mode")
        except CommandRefused as err:
            self._emit("refused", "warning", f"command refused: {err.detail}")

            def flag() -> None:  # the fault word is the loop's: set it there
                self.controller.fault |= safety.FAULT_LIMIT

            self._inbox.put(flag)
            raise

        def apply() -> None:
            c = self.controller
            for i, v in targets:
                c.set_target(i, v, cmd.speed_m_s)
            for i, v in pressures:
                c.set_pressure(i, v)
            if cmd.angle_feedback is not None:
                c.set_angle_feedback(cmd.angle_feedback, self._loop_t_s)
            if cmd.clear_fault:
                c.clear_fault()
                self._emit("mode", "info", "virtual fixture fault cleared by the operator")

        self._inbox.put(apply)

    def set_mode(self, spec: ModeSpec) -> None:
        self._check_live()
        try:  # validates: ValueError for a mode this session cannot run, CommandRefused beyond the limits
            ModeController(spec, self.limits, self.reference, rate_hz=self.rate_hz, emit=lambda *a: None,
                           kinematics=self.controller.kin)  # fmt: skip
        except CommandRefused as err:
            self._emit("refused", "warning", f"mode refused: {err.detail}")
            raise

        def apply() -> None:
            self.controller.apply(spec)
            self.mode = spec
            self._emit("mode", "info", f"mode {spec.mode} (sources {dict(zip(('q1', 'q2', 'z'), spec.axis_sources()))})")

        self._inbox.put(apply)

    def stop(self, reason: str = "stopped by request") -> None:
        if self._finished.is_set():
            raise Conflict(f"session {self.id} has already ended ({self.status})", session_id=self.id)
        if self.stop_reason is None:
            self.stop_reason = reason
        self._stop.set()
        self._wake.set()

    def estop(self) -> None:
        """Emergency stop, from the calling thread: the adapter gets the loop's command with
        the e-stop flag now (between two cycles, never inside one), the session is
        'estopped' from here on, and the loop wakes to end it. Accepted in any live state,
        including holding."""
        if self._finished.is_set():
            raise Conflict(f"session {self.id} has already ended ({self.status})", session_id=self.id)
        with self._io:
            first = not self._estop.is_set()
            self._estop.set()  # under the lock: every later cycle writes with the e-stop flag
            if first:
                self.stop_reason = "emergency stop"
                self.status = "estopped"
                if self._cmd is not None and not self._finished.is_set():
                    t_s = self.now_s()
                    try:
                        self.adapter.write(t_s, 0.0, dataclasses.replace(self._cmd, estop=True))
                        self._emit("estop", "error", f"emergency stop at {t_s:.3f} s: motors commanded to stop", t_s)
                    except DeviceFault as err:  # the loop's next cycle sends it again
                        self._emit("fault", "error", f"e-stop write failed: {err.detail}", t_s)
        self._wake.set()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the session has ended and its file is finished."""
        return self._finished.wait(timeout)

    def join(self, timeout: float | None = None) -> bool:
        """Block until the session's thread is done, `on_finished` included (the catalog
        and validation, in the service); True if it is."""
        self._thread.join(timeout)
        return not self._thread.is_alive()

    @property
    def ended(self) -> bool:
        return self._finished.is_set()

    def _check_live(self) -> None:
        if self._finished.is_set() or self._stop.is_set() or self._estop.is_set():
            raise Conflict(f"session {self.id} is not running ({self.status})", session_id=self.id)

    _loop_t_s = 0.0

    def _emit(self, kind: str, severity: str, text: str, t_s: float | None = None) -> None:
        """An event at session time `t_s` (default the loop's current cycle)."""
        t_ns = self.started_at_ns + int((self._loop_t_s if t_s is None else t_s) * 1e9)
        self.events.append(EventRecord(t_ns, kind, severity, text))

    # ---------------------------------------------------------------- the loop thread
    def _helper_thread(self) -> None:
        """A session helper thread (the recorder): SCHED_FIFO below the loop and off the
        loop's core, as `mrlab session run` gives its own threads (a REST request's thread
        that starts a session runs at normal priority: its threads must not inherit that)."""
        if self.request.realtime_priority != 0:
            helpers_fifo(self.request.realtime_priority)
        realtime.keep_off(self._loop_cpu)

    def _run(self) -> None:
        status = "stopped"
        try:
            status = self._loop()
        except DeviceFault as err:
            status = "failed"
            self.stop_reason = self.stop_reason or f"device fault: {err.detail}"
            self._emit("fault", "error", self.stop_reason)
            self.adapter.on_error(err.detail)
        except Exception as err:
            status = "failed"
            self.stop_reason = self.stop_reason or f"session error: {err!r}"
            self._emit("fault", "error", self.stop_reason)
            log.exception("session %s failed", self.id)
        finally:
            self.status = status
            self._realtime_end()
            self._finish()

    def _loop(self) -> str:
        ad, ctrl, tick, wd = self.adapter, self.controller, self.ticker, self.watchdog
        cmd = DeviceCommand()
        dt = self.dt_s
        inbox = self._inbox
        stop, estop = self._stop, self._estop
        pose = self.pose_input
        overrides: dict[str, float] = {}
        pose_every = max(1, int(round(self.rate_hz / 100.0)))
        n_cycles = self.n_cycles
        meas = COLUMNS[:21]
        use_ref_end = self.request.protocol is not None and self.request.duration_s is None
        # Protocol phases become events as the loop reaches them: a session cut short
        # (stop, e-stop, watchdog, fault, kill) claims only the phases it ran.
        markers = sorted(self.reference.markers)
        mi, nm = 0, len(markers)
        self._realtime()
        if not estop.is_set():
            self.status = "running"
        io = self._io
        self._cmd = cmd
        epoch = time.time_ns()  # the first sample's wall time: t = 0 of the file
        tick.start()
        self.started_at_ns = epoch
        self.metadata["clock_epoch_ns"] = str(epoch)
        self._t0_perf = tick._t0
        self.recorder.epoch_ns = epoch
        wd.beat(0.0)
        k_prev = -1
        last_t_s = 0.0
        while True:
            k, t_ns = tick.wait()
            t_s = t_ns * 1e-9
            self._loop_t_s = t_s
            if tick.woken:  # a stop or e-stop cut the wait short: end now, not at the deadline
                if estop.is_set():
                    with io:
                        return self._estopped(t_s, t_ns, max(t_s - last_t_s, 0.0), cmd, meas)
                return "stopped"
            cycles = 1 if k_prev < 0 else k - k_prev
            step_dt = cycles * dt
            k_prev = k
            last_t_s = t_s
            while mi < nm and markers[mi][0] <= t_s:
                m_t, m_text, m_extent = markers[mi]
                self.events.append(EventRecord(epoch + int(m_t * 1e9), "protocol", "info", m_text, duration_s=m_extent))
                mi += 1
            while not inbox.empty():
                inbox.get_nowait()()
            with io:  # an e-stop from a request thread waits for this cycle's write, never splits it
                if estop.is_set():
                    return self._estopped(t_s, t_ns, step_dt, cmd, meas)
                sample = ad.read(t_s, step_dt)
                if pose is not None:
                    if k % pose_every == 0:
                        got = pose.poll(t_s)
                        if got:
                            overrides = dict(got)
                    if overrides:
                        sample = {**sample, **overrides}
                w = wd.check(t_s)
                if w != "ok":
                    if w == "stop":
                        ctrl.fault |= safety.FAULT_WATCHDOG
                        self.stop_reason = f"watchdog: no heartbeat for {t_s - wd.last_s:.2f} s"
                        self._emit("watchdog", "error", self.stop_reason)
                        ctrl.hold = True
                        ctrl.step(k, t_s, step_dt, sample, cmd)
                        ad.write(t_s, step_dt, cmd)
                        self._push(epoch + t_ns, sample, cmd, meas)
                        return "stopped"
                    if not ctrl.hold:
                        ctrl.hold = True
                        ctrl.fault |= safety.FAULT_WATCHDOG
                        self.status = "holding"
                        self._emit("watchdog", "warning", f"heartbeat late by {t_s - wd.last_s:.2f} s: holding")
                elif ctrl.hold:
                    ctrl.hold = False
                    ctrl.fault &= ~safety.FAULT_WATCHDOG
                    self.status = "running"
                    self._emit("watchdog", "info", f"heartbeat back at {t_s:.3f} s: resuming")
                ctrl.step(k, t_s, step_dt, sample, cmd, cycles)
                ad.write(t_s, step_dt, cmd)
            self._push(epoch + t_ns, sample, cmd, meas)
            tick.done()
            if stop.is_set():
                return "stopped"
            if n_cycles is not None and k + 1 >= n_cycles:
                self.stop_reason = self.stop_reason or "duration reached"
                return "stopped"
            if use_ref_end and ctrl.finished():
                self.stop_reason = self.stop_reason or "protocol complete"
                return "stopped"

    def _estopped(self, t_s: float, t_ns: int, step_dt: float, cmd: DeviceCommand, meas: tuple[str, ...]) -> str:
        """The loop's last cycle after an e-stop (caller holds `_io`): the e-stop command
        again, one sample."""
        ctrl = self.controller
        now_ns = time.perf_counter_ns() - self._t0_perf  # a late loop: its deadline may precede the e-stop
        if now_ns > t_ns:
            step_dt += (now_ns - t_ns) * 1e-9
            t_ns, t_s = now_ns, now_ns * 1e-9
            self._loop_t_s = t_s
        cmd.estop = True
        self.adapter.write(t_s, step_dt, cmd)
        sample = self.adapter.read(t_s, step_dt)
        ctrl.fault |= safety.FAULT_ESTOP
        self.stop_reason = "emergency stop"
        if not any(e.kind == "estop" for e in self.events):
            self._emit("estop", "error", f"emergency stop at {t_s:.3f} s")
        self._push(self.started_at_ns + t_ns, sample, cmd, meas)
        return "estopped"

    def _realtime(self) -> None:
        """SCHED_FIFO on this thread only (Linux: pid 0 = the calling thread), so other
        processes on a loaded machine cannot take the loop's core for whole time slices:
        at the requested priority, by default (None) at DEFAULT_REALTIME_PRIORITY when the
        process may; 0 keeps normal scheduling. Refused is an event, not a failure."""
        prio = self.request.realtime_priority
        if prio == 0:
            return
        asked = prio is not None
        if prio is None:
            prio = DEFAULT_REALTIME_PRIORITY
        extras = []  # what else the loop got (session/realtime.py), in words
        if self.rt.affinity:
            self._mask = realtime.affinity()
            extras.append(realtime.pin_loop(self._loop_cpu))
        if self._lock_text:
            extras.append(self._lock_text)
        if self.rt.gc:
            extras.append(self._gc.pause())
        more = "".join(f"; {x}" for x in extras)
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
            self._emit("realtime", "info", f"loop thread SCHED_FIFO priority {prio}" + ("" if asked else " (default)") + more)
        except (AttributeError, OSError) as exc:
            if asked:
                self._emit("realtime", "warning", f"SCHED_FIFO priority {prio} refused ({exc}); running unprivileged{more}")
            else:
                self._emit("realtime_unavailable", "info", f"SCHED_FIFO not permitted ({exc}); normal scheduling{more}")

    def _realtime_end(self) -> None:
        """The loop thread back to normal scheduling on every core, the collector on and
        the memory unlocked, before the file is finished and catalogued (and, from the CLI,
        validated) in this thread."""
        self._gc.resume()
        if self._locked:
            realtime.unlock_memory()
            self._locked = False
        normal()
        if self._mask:
            realtime.set_affinity(self._mask)

    def _push(self, t_ns: int, s: dict, cmd: DeviceCommand, meas: tuple[str, ...]) -> None:
        ctrl = self.controller
        row = [s.get(name, NAN) for name in meas]
        row += (cmd.q1_m, cmd.q2_m, cmd.z_m, cmd.line1_pa, cmd.line2_pa, cmd.line3_pa,
                ctrl.mode_code, ctrl.fault, cmd.pressure_loop, 1 if ctrl.angle_feedback else 0)  # fmt: skip
        self.ring.push(t_ns, row)

    def _finish(self) -> None:
        for fn in (self.adapter.deactivate, self.adapter.shutdown):
            try:
                fn()
            except DeviceFault as err:
                self._emit("fault", "warning", f"adapter {fn.__name__}: {err.detail}")
        if self.pose_input is not None:
            try:
                self.pose_input.close()
            except Exception as err:
                self._emit("fault", "warning", f"pose input close: {err}")
        st = self.ticker.stats()
        self.final_metadata = {
            "status": self.status,
            "stop_reason": self.stop_reason or "",
            "loop_cycles": str(st.cycles),
            "loop_late_p50_s": f"{st.late_p50_s:.6g}",
            "loop_late_p99_s": f"{st.late_p99_s:.6g}",
            "loop_late_max_s": f"{st.late_max_s:.6g}",
            "loop_overruns": str(st.overruns),
            "loop_skipped": str(st.skipped),
            "samples_lost": str(self.recorder.lost),
            "events": str(len(self.events)),
            "duration_s": f"{self._loop_t_s:.6g}",  # first to last sample (skipped deadlines included)
        }
        try:
            path = self.recorder.finish(self.mcap_path, self.final_metadata)
        except Exception:
            log.exception("session %s: finishing the recording failed; %s stays for recovery", self.id, self.partial_path)
            self._finished.set()
            return
        self._finished.set()
        if self.on_finished is not None:
            try:
                self.on_finished(self.id, path, {**self.metadata, **self.final_metadata})
            except Exception:
                log.exception("session %s: on_finished failed", self.id)

    # ---------------------------------------------------------------- views
    def info(self) -> SessionInfo:
        st = self.ticker.stats()
        return SessionInfo(
            id=self.id,
            status=self.status,  # type: ignore[arg-type]
            adapter=self.request.adapter if not self.simulated or self.request.adapter == "sim" else "sim",
            simulated=self.simulated,
            fallback_reason=self.fallback_reason,
            mode=self.mode,
            protocol=self.request.protocol,
            rate_hz=self.rate_hz,
            started_at_ns=self.started_at_ns,
            elapsed_s=self._loop_t_s,  # session time of the latest cycle
            duration_s=self.duration_s,
            fault=self.controller.fault,
            loop=LoopFigures.model_validate(st.as_dict()),
            mcap_path=str(self.mcap_path if self.ended else self.partial_path),
            events=len(self.events),
            stop_reason=self.stop_reason,
            heartbeat_timeout_s=self.watchdog.policy.timeout_s,
        )

    async def stream(self, rate_hz: float = 20.0, points_hz: float = 100.0) -> AsyncIterator[dict]:
        """Live samples for display: every 1/rate_hz s, the rows since the last message
        decimated to about points_hz, NaN as None, plus new events and the status; ends
        with a message of type 'end' carrying the session info."""
        if not (0 < rate_hz <= 100 and 0 < points_hz <= self.rate_hz):
            raise ValueError(f"rate_hz must be in (0, 100] and points_hz in (0, {self.rate_hz}]")
        stride = max(1, int(round(self.rate_hz / points_hz)))
        nxt = self.ring.count
        ev = 0
        cols = [COLUMNS.index(s) for s in self.signals]
        while True:
            ended = self._finished.is_set()
            b = self.ring.count
            t_ns, vals, a = self.ring.read(nxt, b, stride)
            nxt = a + stride * len(t_ns)
            new_events = self.events[ev:]
            ev += len(new_events)
            if len(t_ns) or new_events:
                yield {
                    "type": "samples",
                    "t_s": [(int(t) - self.started_at_ns) * 1e-9 for t in t_ns],
                    "signals": {
                        name: [None if not math.isfinite(x) else x for x in vals[:, j].tolist()]
                        for name, j in zip(self.signals, cols)
                    },
                    "events": [{"t_s": (e.t_ns - self.started_at_ns) * 1e-9, "kind": e.kind, "severity": e.severity,
                                "text": e.text} for e in new_events],  # fmt: skip
                    "status": self.status,
                    "fault": self.controller.fault,
                }
            if ended:
                yield {"type": "end", "info": self.info().model_dump(mode="json")}
                return
            await asyncio.sleep(1.0 / rate_hz)
