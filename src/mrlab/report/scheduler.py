"""An optional in-service scheduler: one daemon thread that runs the nightly report every
day at a set UTC time. Off by default (Settings.scheduler); cron or a systemd timer
running `mrlab nightly` is the documented alternative (docs/scheduling.md)."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from datetime import UTC, datetime, timedelta
from datetime import time as Time

from mrlab.report.nightly import NightlyOptions, NightlyResult, run_nightly

log = logging.getLogger(__name__)


def parse_at(at: str) -> Time:
    """'HH:MM' (24 h, UTC) -> a time; ValueError naming `at` otherwise."""
    try:
        hh, mm = at.split(":")
        return Time(int(hh), int(mm), tzinfo=UTC)
    except (ValueError, AttributeError):
        raise ValueError(f"at must be a time HH:MM (24 h, UTC), got {at!r}") from None


def next_run(now: datetime, at: Time) -> datetime:
    """The first `at` strictly after `now` (both UTC)."""
    if now.tzinfo is None:
        raise ValueError("now must be timezone-aware")
    now = now.astimezone(UTC)
    candidate = datetime.combine(now.date(), at.replace(tzinfo=None), tzinfo=UTC)
    return candidate if candidate > now else candidate + timedelta(days=1)


class NightlyScheduler:
    """Runs `run_nightly(services, options)` daily at `at` (UTC) on a daemon thread."""

    def __init__(self, services, at: str = "02:00", options: NightlyOptions | None = None, *,
                 clock: Callable[[], datetime] = lambda: datetime.now(UTC)) -> None:
        self.services = services
        self.at = parse_at(at)
        self.options = options or NightlyOptions()
        self._clock = clock
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.last_result: NightlyResult | None = None
        self.last_error: str | None = None
        self.runs = 0

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def next_run(self) -> datetime:
        return next_run(self._clock(), self.at)

    def start(self) -> None:
        if self.running:
            raise RuntimeError("the nightly scheduler is already running")
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name="mrlab-nightly", daemon=True)
        self._thread.start()
        log.info("nightly scheduler started; next report at %s", self.next_run().isoformat())

    def stop(self, timeout_s: float = 30.0) -> None:
        """Stop waiting; a report already running finishes first (up to `timeout_s`)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            self._thread = None

    def run_once(self) -> NightlyResult | None:
        """One report now; failures are logged and kept in `last_error`, never raised."""
        try:
            self.last_result = run_nightly(self.services, self.options)
            self.last_error = None
        except Exception as exc:  # the thread must survive a bad night; the error is kept and logged
            log.exception("nightly report failed")
            self.last_error = f"{type(exc).__name__}: {exc}"
            self.last_result = None
        self.runs += 1
        return self.last_result

    def _loop(self) -> None:
        while not self._stop.is_set():
            wait_s = (self.next_run() - self._clock()).total_seconds()
            if self._stop.wait(max(wait_s, 0.0)):
                return
            self.run_once()
