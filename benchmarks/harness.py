"""Shared benchmark harness: paired, alternating repeats of a target against its baseline
measured in the same run, the median and min-max of the ratio, a verdict from the median,
whole-process timing (wall time and that process's own peak RSS) and temp folders that
are removed. Rows go to stdout and, when `MRLAB_BENCH_ROWS` names a file, to it as JSON
lines (`benchmarks/run_all.py` prints them as one table)."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

ROWS_ENV = "MRLAB_BENCH_ROWS"
QUICK_ENV = "MRLAB_BENCH_QUICK"  # 1: skip the 1-hour cases, fewer repeats (make bench)
BIN = Path(sys.executable).parent


def quick() -> bool:
    return os.environ.get(QUICK_ENV, "") not in ("", "0")


@dataclass
class Proc:
    """One whole process: wall seconds, CPU seconds (user + system: less sensitive to a
    shared machine's load than wall time), its peak RSS (wait4's ru_maxrss, MB), stdout."""

    seconds: float
    cpu_s: float
    peak_rss_mb: float
    stdout: str


def run_process(argv: Sequence[str], *, env: dict[str, str] | None = None, cwd: str | Path | None = None,
                ok_codes: Sequence[int] = (0,)) -> Proc:
    """Time `argv` as a user's shell would, start to exit; its peak RSS from os.wait4.
    Raises with its stderr on an exit status not in `ok_codes`. The parent must stay small: Linux carries
    the parent's high-water mark into the child's ru_maxrss at fork."""
    full_env = {**os.environ, **(env or {})}
    t0 = time.perf_counter()
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        p = subprocess.Popen(list(argv), stdout=out, stderr=err, env=full_env, cwd=cwd)
        _, status, ru = os.wait4(p.pid, 0)
        dt = time.perf_counter() - t0
        p.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        if p.returncode not in ok_codes:
            raise RuntimeError(f"{' '.join(map(str, argv))} exited {p.returncode}:\n"
                               f"{err.read().decode(errors='replace')[-4000:]}")
        return Proc(dt, ru.ru_utime + ru.ru_stime, ru.ru_maxrss / 1024.0, out.read().decode(errors="replace"))


def python(*code_or_args: str) -> list[str]:
    """argv of this interpreter (the project's venv)."""
    return [sys.executable, *code_or_args]


def tool(name: str) -> str:
    """A console script of this venv (`mrlab`)."""
    return str(BIN / name)


@contextlib.contextmanager
def tempdir(prefix: str = "mrlab-bench-") -> Iterator[Path]:
    """A temp folder removed on exit, also on error."""
    d = Path(tempfile.mkdtemp(prefix=prefix))
    try:
        yield d
    finally:
        shutil.rmtree(d, ignore_errors=True)


@dataclass
class Paired:
    """Paired repeats: ratio = target / baseline per pair (lower is better for times)."""

    target_s: list[float]
    baseline_s: list[float]
    ratios: list[float] = field(init=False)

    def __post_init__(self) -> None:
        self.ratios = [t / b for t, b in zip(self.target_s, self.baseline_s)]

    @property
    def median(self) -> float:
        return statistics.median(self.ratios)

    def span(self, invert: bool = False) -> str:
        r = [1 / x for x in self.ratios] if invert else self.ratios
        return f"{statistics.median(r):.2f}x ({min(r):.2f}-{max(r):.2f})"


def paired(target: Callable[[int], float], baseline: Callable[[int], float], repeats: int = 5) -> Paired:
    """Alternate target and baseline `repeats` times (order swapped every pair so that a
    drifting load hits both alike); each callable gets the repeat index and returns seconds."""
    if repeats < 1:
        raise ValueError("repeats must be >= 1")
    ts, bs = [], []
    for i in range(repeats):
        if i % 2 == 0:
            t = target(i)
            b = baseline(i)
        else:
            b = baseline(i)
            t = target(i)
        ts.append(t)
        bs.append(b)
    return Paired(ts, bs)


def wait_healthy(base_url: str, tries: int) -> None:
    """Poll `base_url`/health every 0.25 s (at most `tries` times) until a service answers 200."""
    import httpx

    for _ in range(tries):
        try:
            if httpx.get(f"{base_url}/health", timeout=1).status_code == 200:
                return
        except httpx.HTTPError:
            time.sleep(0.25)


def verdict(value: float, op: str, limit: float) -> str:
    ok = {"<": value < limit, "<=": value <= limit, ">": value > limit, ">=": value >= limit}[op]
    return "PASS" if ok else "FAIL"


def emit(figure: str, target: str, measured: str, verdict_: str, *, level: str = "end to end", note: str = "",
         ratios: Sequence[float] | None = None) -> None:
    """One table row: printed, and appended to $MRLAB_BENCH_ROWS when set. `level` says
    what path it measures: 'end to end' (a user's process or request) or 'kernel';
    `ratios` (target / baseline of each pair, or one ratio) fill the table's median and
    min-max columns; the 1-minute load average at the time is recorded with the row."""
    row = {"figure": figure, "target": target, "measured": measured, "verdict": verdict_, "level": level, "note": note,
           "load": round(os.getloadavg()[0], 1)}
    if ratios:
        row |= {"ratio": statistics.median(ratios), "ratio_min": min(ratios), "ratio_max": max(ratios), "pairs": len(ratios)}
    print(f"[{verdict_}] {figure}: {measured} (target {target}; {level}){' - ' + note if note else ''}", flush=True)
    path = os.environ.get(ROWS_ENV)
    if path:
        with open(path, "a") as fh:
            fh.write(json.dumps(row) + "\n")


def ratio_row(figure: str, p: Paired, op: str, limit: float, *, invert: bool = False, level: str = "end to end",
              note: str = "", measured: str = "") -> None:
    """Emit a paired ratio: target/baseline (or baseline/target with `invert`, a speed-up);
    `measured` adds figures (times, CPU seconds) before the ratio."""
    r = [1 / x for x in p.ratios] if invert else p.ratios
    med = statistics.median(r)
    text = f"{p.span(invert)} over {len(r)} pairs"
    emit(figure, f"{op} {limit:g}x", f"{measured}; {text}" if measured else text, verdict(med, op, limit), level=level,
         note=note, ratios=r)


def load() -> str:
    """Machine and load, for the record: nproc and the 1/5/15-min load averages."""
    la = os.getloadavg()
    return f"nproc {os.cpu_count()}, load average {la[0]:.2f} {la[1]:.2f} {la[2]:.2f}"

