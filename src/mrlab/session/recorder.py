"""Recording of a live session: the control loop appends each cycle's row to a ring
buffer (a few microseconds, no I/O); a recorder thread drains it every `flush_s`, writes
whole columns to MCAP, writes the events, and flushes, so a process killed at any moment
leaves a `.mcap.partial` file that `recover_orphans` restores up to the last flush.

The recorder holds an exclusive `flock` on its partial file while it writes; the kernel
drops it when the process dies, so `recover_orphans` (in this process or any other on the
same data folder, e.g. `mrlab session run` beside `mrlab serve`) never takes the file of
a session that is still running."""

from __future__ import annotations

import json
import os
import threading
import time
from collections.abc import Callable, Set
from dataclasses import dataclass
from pathlib import Path

import numpy as np

try:
    import fcntl
except ImportError:  # not POSIX: only the in-process `active` set protects running sessions
    fcntl = None  # type: ignore[assignment]

from mrlab import topic_names
from mrlab.devices.port import MEASURED_SIGNALS
from mrlab.schemas import registry
from mrlab.signals import TopicFrame
from mrlab.store.mcap.foxglove import log_bytes

CMD_SIGNALS = ("cmd_q1", "cmd_q2", "cmd_z", "cmd_line1", "cmd_line2", "cmd_line3")
CTRL_SIGNALS = ("ctrl_mode", "ctrl_fault", "ctrl_pressure_loop", "ctrl_angle_feedback")
COLUMNS: tuple[str, ...] = MEASURED_SIGNALS + CMD_SIGNALS + CTRL_SIGNALS
COL = {name: i for i, name in enumerate(COLUMNS)}
PARTIAL = ".mcap.partial"
SIDECAR = ".session.json"


class SampleRing:
    """Fixed-size ring of rows (t_ns, COLUMNS) with one writer (the loop) and readers
    that copy ranges [a, b) of the monotonic row count. Readers only see whole rows: the
    count is bumped after the row is written."""

    def __init__(self, capacity: int = 1 << 13) -> None:
        if capacity < 2:
            raise ValueError(f"capacity must be >= 2, got {capacity}")
        self.capacity = capacity
        self.t_ns = np.zeros(capacity, dtype=np.int64)
        self.values = np.full((capacity, len(COLUMNS)), np.nan)
        self.count = 0

    def push(self, t_ns: int, row: list[float]) -> None:
        i = self.count % self.capacity
        self.t_ns[i] = t_ns
        self.values[i] = row
        self.count += 1

    def read(self, a: int, b: int, stride: int = 1) -> tuple[np.ndarray, np.ndarray, int]:
        """Rows a..b-1 (every `stride`-th), clipped to what the ring still holds; returns
        (t_ns, values, first row index actually returned)."""
        a = max(a, b - self.capacity + 1)  # row b - capacity may be mid-overwrite
        if b <= a:
            return self.t_ns[:0].copy(), self.values[:0].copy(), a
        idx = np.arange(a, b, stride) % self.capacity
        return self.t_ns[idx], self.values[idx], a


@dataclass
class EventRecord:
    t_ns: int
    kind: str
    severity: str
    text: str
    source: str = "session"
    duration_s: float = 0.0


def topic_layout(columns: tuple[str, ...] = COLUMNS) -> dict[str, list[tuple[str, int]]]:
    """topic -> [(field name, column index)] for the ring's columns."""
    reg = registry()
    out: dict[str, list[tuple[str, int]]] = {}
    for j, name in enumerate(columns):
        spec, f = reg.signals[name]
        out.setdefault(spec.topic, []).append((f.name, j))
    return out


class Recorder:
    """Writes a session to `path` (`<id>.mcap.partial`) from a thread. `sinks` receive each
    drained block (t_ns, values) after it is written (e.g. the Rerun stream), off the
    loop thread; a failing sink is dropped with an event, never stops the recording.

    Nothing but the header is written until the loop sets `epoch_ns` (the wall time of its
    first sample): then the `mrlab.run` metadata with that `clock_epoch_ns`, the samples and
    the events, none stamped before it."""

    def __init__(self, path: Path, ring: SampleRing, events: list, metadata: dict[str, str], *,
                 flush_s: float = 0.5, topics: set[str] | None = None) -> None:  # fmt: skip
        from mrlab.store.mcap.writer import (
            RunMcapWriter,  # deferred: start-up time (issue 19), loads mcap only when used
        )

        if not 0 < flush_s <= 1.0:
            raise ValueError(f"flush_s must be in (0, 1] (recoverable up to the last second), got {flush_s}")
        self.path = Path(path)
        self.ring = ring
        self.events = events
        self.flush_s = flush_s
        self.layout = {t: fs for t, fs in topic_layout().items() if topics is None or t in topics}
        self._file = open(self.path, "wb")
        _lock(self._file)
        self.writer = RunMcapWriter(self._file, chunk_size=1 << 20)
        for topic in self.layout:
            self.writer.register_topic(topic)
        self._events_channel = self.writer.register_topic(topic_names.EVENTS)
        self.metadata = metadata
        self.epoch_ns: int | None = None
        self._meta_written = False
        self.writer.flush()
        self.sinks: list[Callable[[np.ndarray, np.ndarray], None]] = []
        self.sink_errors: list[str] = []
        self.done = 0
        self.lost = 0
        self.flushes = 0
        self.max_flush_gap_s = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"recorder-{self.path.stem}", daemon=True)
        self.setup: Callable[[], None] | None = None  # run first in the recorder's thread (its scheduling)
        self._events_written = 0

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        if self.setup is not None:
            self.setup()
        last = time.monotonic()
        while not self._stop.wait(self.flush_s):
            self.drain()
            now = time.monotonic()
            self.max_flush_gap_s = max(self.max_flush_gap_s, now - last)
            last = now

    def drain(self) -> int:
        """Write everything the ring holds beyond what was written; flush. Returns rows."""
        b = self.ring.count  # read before epoch_ns: the loop sets the epoch before its first row
        if self.epoch_ns is None:
            return 0
        if not self._meta_written:
            self.writer.add_metadata("mrlab.run", {**self.metadata, "clock_epoch_ns": str(self.epoch_ns)})
            self._meta_written = True
        t_ns, vals, a = self.ring.read(self.done, b)
        if a > self.done:
            self.lost += a - self.done
            self.events.append(EventRecord(int(t_ns[0]) if t_ns.size else 0, "recording", "error",
                                           f"recorder fell behind: {a - self.done} samples lost"))  # fmt: skip
        self.done = b
        if t_ns.size:
            frames = {
                topic: TopicFrame(t_ns, {name: vals[:, j] for name, j in fields}) for topic, fields in self.layout.items()
            }
            self.writer.write_frames(frames)
        self._write_events(self.epoch_ns)
        self.writer.flush()
        self.flushes += 1
        if t_ns.size:
            for sink in list(self.sinks):
                try:
                    sink(t_ns, vals)
                except Exception as exc:
                    self.sinks.remove(sink)
                    self.sink_errors.append(str(exc))
                    self.events.append(EventRecord(int(t_ns[-1]), "stream", "warning", f"live stream dropped: {exc}"))
        return int(t_ns.size)

    def _write_events(self, epoch_ns: int) -> None:
        while self._events_written < len(self.events):
            ev: EventRecord = self.events[self._events_written]
            t_ns = max(epoch_ns, ev.t_ns)
            data = log_bytes(t_ns, {"kind": ev.kind, "severity": ev.severity, "text": ev.text, "source": ev.source,
                                    "duration_s": ev.duration_s})
            self.writer.write_message(self._events_channel, t_ns, data)
            self._events_written += 1

    def finish(self, final_path: Path, extra_metadata: dict[str, str] | None = None) -> Path:
        """Stop the thread, write the rest, the summary and footer; rename to `final_path`."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()
        if self.epoch_ns is None:  # the loop never started (failed before): stamp the end
            self.epoch_ns = time.time_ns()
        self.drain()
        self._close_sinks()
        if extra_metadata:
            self.writer.add_metadata("mrlab.session", extra_metadata)
        self.writer.finish(fsync=True)
        self._file.close()
        os.replace(self.path, final_path)
        return Path(final_path)

    def _close_sinks(self) -> None:
        for sink in self.sinks:
            close = getattr(sink, "close", None)
            if close is not None:
                try:
                    close()
                except Exception as exc:
                    self.sink_errors.append(str(exc))
        self.sinks = []

    def abandon(self) -> None:
        """Stop without finishing (the partial file stays for recovery)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()
        try:
            self.drain()
        finally:
            self._file.close()


@dataclass(frozen=True)
class RecoveredSession:
    """An unfinished session file restored at start-up."""

    session_id: str
    mcap_path: Path
    metadata: dict[str, str]
    source_path: Path


def write_sidecar(path: Path, data: dict) -> None:
    """Atomic JSON beside the partial file: what the session was (for recovery)."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True))
    os.replace(tmp, path)


def _lock(fh) -> bool:
    """Take the exclusive lock of a session file without waiting; False if another open
    file (this process or another) holds it."""
    if fcntl is None:
        return True
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except BlockingIOError:
        return False


def in_use(path: Path) -> bool:
    """Whether a live recorder (any process) is writing `path`."""
    try:
        with open(path, "rb") as fh:
            return not _lock(fh)
    except FileNotFoundError:
        return False


def recover_orphans(sessions_dir: Path, active: Set[str] = frozenset()) -> list[RecoveredSession]:
    """Find `*.mcap.partial` files of sessions not running (a killed process left them:
    not in `active`, not locked by a live recorder of any process), restore each with
    `mrlab.store.mcap.recover.recover` to `<id>.mcap`, remove the partial, and return what
    was recovered (the caller catalogues them)."""
    from mrlab.store.mcap.recover import recover  # deferred: start-up time (issue 19), loads mcap only when used

    sessions_dir = Path(sessions_dir)
    out: list[RecoveredSession] = []
    if not sessions_dir.is_dir():
        return out
    for src in sorted(sessions_dir.glob("*" + PARTIAL)):
        sid = src.name[: -len(PARTIAL)]
        if sid in active or in_use(src):
            continue
        dst = sessions_dir / f"{sid}.mcap"
        side = sessions_dir / f"{sid}{SIDECAR}"
        meta: dict[str, str] = {}
        if side.exists():
            meta = {str(k): str(v) for k, v in json.loads(side.read_text()).get("metadata", {}).items()}
        tmp = dst.with_suffix(".mcap.recovering")
        recover(src, tmp)
        os.replace(tmp, dst)
        src.unlink()
        meta["recovered"] = "true"
        if side.exists():
            data = json.loads(side.read_text())
            data["status"] = "recovered"
            data["metadata"] = meta
            write_sidecar(side, data)
        out.append(RecoveredSession(sid, dst, meta, src))
    return out
