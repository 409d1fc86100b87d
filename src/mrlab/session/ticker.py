"""Deadline scheduling for the control loop: absolute deadlines on `perf_counter_ns`,
coarse `time.sleep` up to a spin margin before each deadline, then a short spin, so a cycle
starts within microseconds of its deadline when the machine allows. Measures how late
each cycle starts and counts overruns (a cycle whose work ran past the next deadline)."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LoopStats:
    """Start lateness (s) percentiles over the cycles run, overruns and skipped deadlines."""

    cycles: int
    rate_hz: float
    late_p50_s: float
    late_p99_s: float
    late_max_s: float
    work_p99_s: float
    overruns: int
    skipped: int

    def as_dict(self) -> dict[str, float]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


class Ticker:
    """Yields cycle deadlines `period_ns` apart. `wait()` blocks until the next deadline
    and returns (k, t_ns) with k the cycle index and t_ns its deadline relative to start;
    `done()` marks the end of the cycle's work. If a cycle overran by whole periods, the
    missed deadlines are skipped (counted), never run in a burst.

    `wake`: an event that cuts a long wait short (stop, e-stop): `wait()` then returns at
    once with the time reached instead of a deadline and sets `woken`; waits shorter than
    `WAKE_MIN_S` sleep as usual (the cycle is at most that late to notice)."""

    WAKE_MIN_S = 2e-3

    def __init__(self, rate_hz: float, *, spin_s: float = 200e-6, history: int = 1 << 16,
                 wake: threading.Event | None = None) -> None:  # fmt: skip
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        if spin_s < 0:
            raise ValueError(f"spin_s must be >= 0, got {spin_s}")
        self.rate_hz = float(rate_hz)
        self.period_ns = int(round(1e9 / rate_hz))
        self.spin_ns = int(spin_s * 1e9)
        self._late = np.zeros(history, dtype=np.int64)  # ring of recent start lateness
        self._work = np.zeros(history, dtype=np.int64)
        self._hist = history
        self.cycles = 0
        self.overruns = 0
        self.skipped = 0
        self.late_max_ns = 0
        self._t0 = 0
        self._k = 0
        self._deadline = 0
        self._start = 0
        self.wake = wake
        self.woken = False

    def start(self) -> None:
        self._t0 = time.perf_counter_ns()
        self._k = 0
        self._deadline = self._t0

    def wait(self) -> tuple[int, int]:
        pc = time.perf_counter_ns
        deadline = self._deadline
        remaining = deadline - pc() - self.spin_ns
        if remaining > 0:
            if self.wake is not None and remaining > self.WAKE_MIN_S * 1e9:
                if self.wake.wait(remaining * 1e-9):
                    self.woken = True
                    return self._k, pc() - self._t0
            else:
                time.sleep(remaining * 1e-9)
        now = pc()
        while now < deadline:
            now = pc()
        late = now - deadline
        i = self.cycles % self._hist
        self._late[i] = late
        if late > self.late_max_ns:
            self.late_max_ns = late
        self._start = now
        return self._k, deadline - self._t0

    def done(self) -> None:
        now = time.perf_counter_ns()
        self._work[self.cycles % self._hist] = now - self._start
        self.cycles += 1
        self._k += 1
        self._deadline += self.period_ns
        if now > self._deadline:
            self.overruns += 1
            behind = (now - self._deadline) // self.period_ns
            if behind:
                self.skipped += int(behind)
                self._k += int(behind)
                self._deadline += int(behind) * self.period_ns

    def stats(self) -> LoopStats:
        n = min(self.cycles, self._hist)
        late = self._late[:n] if n else np.zeros(1, dtype=np.int64)
        work = self._work[:n] if n else np.zeros(1, dtype=np.int64)
        return LoopStats(
            cycles=self.cycles,
            rate_hz=self.rate_hz,
            late_p50_s=float(np.percentile(late, 50)) * 1e-9,
            late_p99_s=float(np.percentile(late, 99)) * 1e-9,
            late_max_s=self.late_max_ns * 1e-9,
            work_p99_s=float(np.percentile(work, 99)) * 1e-9,
            overruns=self.overruns,
            skipped=self.skipped,
        )
