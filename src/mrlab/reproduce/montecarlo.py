"""Run protocols on Monte Carlo draws of the parameters and collect each figure: one task
= one protocol at one line length on one draw (C1's assisted run with its unassisted
baseline), simulated and validated in a worker process; figures summarised as
distributions (median, 5-95 %, n)."""

from __future__ import annotations

import math
import multiprocessing
import os
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from mrlab.reproduce.figures import Figure, load_figures
from mrlab.sim import simulate
from mrlab.sim.parameters import SimParameters
from mrlab.units import FT_M
from mrlab.validate import load_spec, validate_run

PAPER_LENGTHS_FT = (15.0, 30.0, 40.0, 45.0)  # G4: the line lengths the paper's benches used
BASELINES = {"penetration": "penetration_baseline"}  # a protocol whose figures need a baseline run
SKIP = frozenset(BASELINES.values())  # run as the baseline of another, not on their own


@dataclass(frozen=True)
class Task:
    protocol: str
    length_ft: float
    draw: int
    seed: int
    params_json: str


@dataclass
class Observation:
    """What one task measured: check_id -> (value or NaN, status)."""

    protocol: str
    length_ft: float
    draw: int
    values: dict[str, tuple[float, str]]
    seconds: float
    error: str | None = None
    cpu_s: float = 0.0  # CPU seconds of the task in its worker (wall `seconds` grows with the load)


@dataclass
class Distribution:
    n: int
    median: float
    p5: float
    p95: float
    n_missing: int = 0
    statuses: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict:
        fin = lambda x: x if math.isfinite(x) else None  # noqa: E731
        return {"n": self.n, "median": fin(self.median), "p5": fin(self.p5), "p95": fin(self.p95),
                "n_missing": self.n_missing, "statuses": self.statuses}


def distribution(values: Iterable[float], statuses: Iterable[str] = ()) -> Distribution:
    v = np.array([x for x in values], dtype=float)
    ok = v[np.isfinite(v)]
    st: dict[str, int] = {}
    for s in statuses:
        st[s] = st.get(s, 0) + 1
    if ok.size == 0:
        return Distribution(0, math.nan, math.nan, math.nan, int(v.size), st)
    p5, med, p95 = np.percentile(ok, [5, 50, 95])
    return Distribution(int(ok.size), float(med), float(p5), float(p95), int(v.size - ok.size), st)


@lru_cache(maxsize=1)
def _detail_figures() -> tuple[Figure, ...]:
    return tuple(f for f in load_figures(load_spec()) if f.detail)


def run_task(task: Task) -> Observation:
    """Simulate and validate one task (in a worker: no shared state)."""
    t0, c0 = time.perf_counter(), time.process_time()
    params = SimParameters.from_json(task.params_json)
    length_m = task.length_ft * FT_M
    try:
        run = simulate(task.protocol, tubing_length_m=length_m, seed=task.seed, params=params)
        baseline = None
        if task.protocol in BASELINES:
            baseline = simulate(BASELINES[task.protocol], tubing_length_m=length_m, seed=task.seed, params=params)
        res = validate_run(run, load_spec(), baseline=baseline)
        values: dict[str, tuple[float, str]] = {v.check_id: (v.value if v.status in ("pass", "fail") else math.nan, v.status) for v in res.verdicts}
        by_id = {v.check_id: v for v in res.verdicts}
        for f in _detail_figures():  # figures a verdict reports in its details (C4's open loop)
            v = by_id.get(f.verdict)
            if v is not None:
                x = v.details.get(f.detail)  # measured even when the verdict itself is inconclusive
                values[f.check_id] = (float(x) if isinstance(x, (int, float)) else math.nan, v.status)
        return Observation(task.protocol, task.length_ft, task.draw, values, time.perf_counter() - t0,
                           cpu_s=time.process_time() - c0)
    except (ValueError, ArithmeticError) as exc:
        return Observation(task.protocol, task.length_ft, task.draw, {}, time.perf_counter() - t0,
                           error=f"{type(exc).__name__}: {exc}"[:500], cpu_s=time.process_time() - c0)


def tasks(protocols: Iterable[str], lengths_ft: Iterable[float], draws: list[SimParameters], seed: int = 0) -> list[Task]:
    out = []
    for k, p in enumerate(draws):
        js = p.to_json()
        for proto in protocols:
            if proto in SKIP:
                continue
            for L in lengths_ft:
                out.append(Task(proto, float(L), k, seed + k, js))
    # longest first: a pool finishes sooner when the long tasks do not come last
    order = {"chirp": 0, "staircase": 1, "angle_compensation": 2, "insertion_steps": 3}
    return sorted(out, key=lambda t: (order.get(t.protocol, 9), t.draw, t.length_ft))


def run_tasks(todo: list[Task], workers: int = 2,
              progress: Callable[[int, int], None] | None = None) -> list[Observation]:
    """Every task, in `workers` processes (1: in this process)."""
    out: list[Observation] = []
    if workers <= 1:
        for i, t in enumerate(todo):
            out.append(run_task(t))
            if progress:
                progress(i + 1, len(todo))
        return out
    ctx = multiprocessing.get_context("forkserver" if os.name == "posix" else "spawn")
    with ProcessPoolExecutor(workers, mp_context=ctx) as pool:
        for i, obs in enumerate(pool.map(run_task, todo)):
            out.append(obs)
            if progress:
                progress(i + 1, len(todo))
    return out
