"""Optional live view in a Rerun viewer over gRPC, off the control loop and off the
recorder: the recorder hands each drained block to a bounded queue; a streaming process
connects (the SDK may block seconds on an unreachable viewer) and sends the
blocks as columns (`rr.send_columns`) in the replay dashboard's layout."""

from __future__ import annotations

import multiprocessing as mp
import queue
import time

import numpy as np

from mrlab.schemas import registry
from mrlab.session.recorder import COLUMNS
from mrlab.signals import RunSignals, TopicFrame

FLUSH_TIMEOUT_S = 2.0
# a spawned child imports rerun and the dashboards before it reads a block: on a loaded
# machine that takes seconds, and closing before it is ready would drop every block
STARTUP_TIMEOUT_S = 30.0


def rerun_sink(url: str | None, session_id: str, signals: tuple[str, ...], *, kind: str = "free",
               t0_ns: int = 0, save_path: str | None = None) -> ProcessSink:
    """A recorder sink streaming to the viewer at `url` (e.g. rerun+http://127.0.0.1:9876/proxy)
    (or saving to `save_path`) with the dashboard of the session's experiment `kind`
    (`mrlab.replay`): the same entities and blueprint as the replay of the finished run.
    The exporter costs ~30 ms per 0.5 s block, mostly holding the GIL, so it runs in its
    own process: the control loop never waits for it."""
    return ProcessSink(_stream_main, (url, save_path, session_id, tuple(signals), kind, int(t0_ns)))


def _stream_main(q, ready, url, save_path, session_id, signals, kind, t0_ns) -> None:
    """Child process: build the sink, say so through `ready`, then send every queued block
    until None."""
    # rerun and the dashboards load here, in the streaming child: the session process
    # that spawns it (and the CLI) never pays for them
    import rerun as rr  # deferred: start-up time (issue 19), loads rerun only when used

    from mrlab.replay.blueprints import (
        blueprint_for,  # deferred: start-up time (issue 19), loads mcap, pyarrow, rerun, scipy only when used
    )

    rec = rr.RecordingStream("mrlab", recording_id=session_id)
    bp = blueprint_for(kind)
    if save_path:
        rec.save(save_path, default_blueprint=bp)
    else:
        rec.connect_grpc(url, default_blueprint=bp)
    sink = dashboard_sink(rec, signals, t0_ns)
    ready.set()
    try:
        while (item := q.get()) is not None:
            sink(*item)
    finally:
        sink.close()


class ProcessSink:
    """A sink whose work runs in a child process (spawned: no inherited threads or
    locks) fed through a bounded queue; the caller never blocks: when the queue is full
    the block is dropped (counted). A child that died is reported through `__call__`."""

    def __init__(self, target, args: tuple, maxsize: int = 64) -> None:
        ctx = mp.get_context("spawn")
        self._q = ctx.Queue(maxsize)
        self._ready = ctx.Event()
        self.dropped = 0
        self.error: str | None = None
        self._proc = ctx.Process(target=target, args=(self._q, self._ready, *args), name="mrlab-live-stream",
                                 daemon=True)
        self._proc.start()

    def __call__(self, t_ns: np.ndarray, values: np.ndarray) -> None:
        if not self._proc.is_alive():
            self._release_queue()
            raise RuntimeError(f"live stream process exited with code {self._proc.exitcode}")
        try:
            self._q.put_nowait((t_ns, values))
        except queue.Full:
            self.dropped += 1

    def close(self, timeout_s: float = 5.0) -> None:
        """Send what is queued, flush (bounded), stop; waits at most STARTUP_TIMEOUT_S for a
        child still starting up, then never longer than ~timeout_s."""
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while self._proc.is_alive() and not self._ready.wait(0.1) and time.monotonic() < deadline:
            pass
        if self._proc.is_alive():
            try:
                self._q.put(None, timeout=1.0)
            except queue.Full:
                pass
            self._proc.join(timeout_s)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(1.0)
        self._release_queue()

    def _release_queue(self) -> None:
        """The child is gone: nothing will read the pipe again. Without this the queue's
        feeder thread, blocked writing blocks the child never took (a viewer that never
        answered), is joined at interpreter exit and the process never exits."""
        self._q.cancel_join_thread()
        self._q.close()


class DashboardSink:
    """Sink sending each block through the replay exporter (`mrlab.replay.export.log_run`)
    as a small run, so the kind's blueprint shows it live. `close()` flushes."""

    def __init__(self, rec, signals: tuple[str, ...], t0_ns: int) -> None:
        from mrlab.replay.export import (
            log_run,  # deferred: start-up time (issue 19), loads mcap, pyarrow, rerun, scipy only when used
        )

        self._log_run = log_run
        self.recording = rec
        self.t0_ns = t0_ns
        reg = registry()
        self.layout: dict[str, list[tuple[str, int]]] = {}
        for name in signals:
            spec, f = reg.signals[name]
            self.layout.setdefault(spec.topic, []).append((f.name, COLUMNS.index(name)))

    def __call__(self, t_ns: np.ndarray, values: np.ndarray) -> None:
        topics = {topic: TopicFrame(t_ns, {fname: values[:, j] for fname, j in fields})
                  for topic, fields in self.layout.items()}
        self._log_run(self.recording, RunSignals(topics=topics, t0_ns=self.t0_ns))

    def close(self) -> None:
        self.recording.flush(timeout_sec=FLUSH_TIMEOUT_S)
        self.recording.disconnect()


def dashboard_sink(rec, signals: tuple[str, ...], t0_ns: int) -> DashboardSink:
    """The `DashboardSink` of one recording stream."""
    return DashboardSink(rec, signals, t0_ns)
