"""Fan-out benchmark (issue 10): N cold validations (default 40) in this process, on the
local process pool and on a Dask LocalCluster.

Seeding (not measured): for each executor its own data folder with the same N short
staircase runs (9.5 s at 100 Hz, 4 rigs; `bench_report.seed`), catalogued without
verdicts, so every executor validates all N from cold. Then `validate_many` over the N
ids under the latest spec:
  in-process     `InProcessExecutor` (the baseline)
  process pool   `ProcessPoolValidationExecutor`, --workers spawned processes
  dask-local     `DaskValidationExecutor` on a LocalCluster of --workers single-threaded
                 worker processes (started inside the measurement, like a nightly does)
Prints per executor: wall time (start-up included), runs/s, the ratio to the baseline,
the steady rate over the second half of the outcomes (start-up excluded), and peak RSS of this process
(cumulative: ru_maxrss never goes down) and of the largest worker. The ratios are bounded
by the cores the machine has (`os.cpu_count()`, printed) and by what else runs on it.

Usage: python benchmarks/bench_fanout.py [--runs N] [--workers W] [--keep DIR]
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import harness as h  # noqa: E402

from benchmarks.bench_report import seed  # noqa: E402
from mrlab.report.dask_executor import DaskValidationExecutor  # noqa: E402
from mrlab.report.executor import InProcessExecutor, ProcessPoolValidationExecutor, WorkerConfig  # noqa: E402
from mrlab.services import Services  # noqa: E402
from mrlab.settings import Settings  # noqa: E402
from mrlab.store.catalog.tables import Run  # noqa: E402


def rss_mb(who: int = resource.RUSAGE_SELF) -> float:
    return resource.getrusage(who).ru_maxrss / 1024.0


def _worker_peak_rss_mb() -> float:  # runs on a Dask worker
    import resource as r

    return r.getrusage(r.RUSAGE_SELF).ru_maxrss / 1024.0


def _ids(services: Services) -> list[str]:
    with services.catalog.session() as s:
        return sorted(s.scalars(Run.__table__.select().with_only_columns(Run.id)))


def measure(ex, ids: list[str]) -> dict:
    """Wall time of validating `ids` cold on `ex`, the time to the first outcome, and the
    rate over the second half of the outcomes (every worker warm by then)."""
    t0 = time.perf_counter()
    stamps = []
    bad = []
    for out in ex.validate_many(iter(ids), None):
        stamps.append(time.perf_counter())
        if out.error or out.cached:
            bad.append(out)
    wall = time.perf_counter() - t0
    assert len(stamps) == len(ids), f"{len(stamps)} outcomes for {len(ids)} runs"
    assert not bad, f"every run must validate cold without error: {bad[:3]}"
    half = len(stamps) // 2
    span = stamps[-1] - stamps[half - 1]
    return {"wall": wall, "first": stamps[0] - t0, "rate": len(ids) / wall,
            "steady": (len(stamps) - half) / span if span > 0 else float("nan")}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--workers", type=int, default=2, help="pool processes and Dask workers (default 2)")
    ap.add_argument("--keep", type=Path, default=None, help="keep the data folders under this folder")
    args = ap.parse_args()
    if args.runs < 2 or args.workers < 2:
        ap.error("--runs and --workers must be >= 2")

    root = args.keep or Path(tempfile.mkdtemp(prefix="mrlab-bench-fanout-"))
    rows: list[tuple[str, dict, float, str]] = []
    print(f"{args.runs} cold validations, {args.workers} workers, os.cpu_count() = {os.cpu_count()}, "
          f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    try:
        for name in ("in-process", "process pool", "dask-local"):
            services = Services(Settings(data_dir=root / name.replace(" ", "-") / "data", auto_validate=False))
            try:
                t = time.perf_counter()
                seed(services, args.runs, np.random.default_rng(10))
                ids = _ids(services)
                seeded_s = time.perf_counter() - t
                workers_rss = "-"
                if name == "in-process":
                    r = measure(InProcessExecutor(services.validator), ids)
                elif name == "process pool":
                    ex = ProcessPoolValidationExecutor(services.catalog.url, services.store.data_dir,
                                                       workers=args.workers)
                    try:
                        r = measure(ex, ids)
                    finally:
                        ex.close()
                    workers_rss = f"{rss_mb(resource.RUSAGE_CHILDREN):.0f} MB"  # largest child reaped so far
                else:
                    ex = DaskValidationExecutor(WorkerConfig.of(services), workers=args.workers)
                    try:
                        r = measure(ex, ids)
                        peaks = ex.client.run(_worker_peak_rss_mb)
                        workers_rss = f"{max(peaks.values()):.0f} MB"
                    finally:
                        ex.close()
                rows.append((name, r, rss_mb(), workers_rss))
                print(f"  {name}: seeded {len(ids)} runs in {seeded_s:.1f} s (not measured), validated in "
                      f"{r['wall']:.2f} s", flush=True)
            finally:
                services.shutdown()
    finally:
        if args.keep is None:
            shutil.rmtree(root, ignore_errors=True)

    base = rows[0][1]["wall"]
    print(f"\n{'executor':14} {'wall s':>8} {'runs/s':>7} {'vs in-proc':>10} {'1st out s':>9} {'steady/s':>8} "
          f"{'RSS self':>9} {'RSS worker':>10}  ({'steady vs':>9})")
    for name, r, self_rss, w_rss in rows:
        print(f"{name:14} {r['wall']:8.2f} {r['rate']:7.2f} {base / r['wall']:9.2f}x {r['first']:9.2f} "
              f"{r['steady']:8.2f} {self_rss:6.0f} MB {w_rss:>10}  ({r['steady'] / rows[0][1]['steady']:8.2f}x)")
    print("wall and runs/s include start-up (pool spawn, LocalCluster start, worker imports); "
          "steady/s is the rate over the second half of the outcomes.")
    for name, r, _, w_rss in rows[1:]:  # no target (docs/scheduling.md: fanning out pays only with enough work)
        h.emit(f"{args.runs} cold validations on {name} ({args.workers} workers) / in-process: wall, start-up included",
               "(reported)", f"{r['wall']:.2f} s vs {base:.2f} s ({r['rate']:.2f} vs {rows[0][1]['rate']:.2f} runs/s); "
               f"steady rate {r['steady'] / rows[0][1]['steady']:.2f}x in-process's; worker peak RSS {w_rss}", "-",
               level="kernel", ratios=[r["wall"] / base], note="one pair")
    return 0


if __name__ == "__main__":
    sys.exit(main())
