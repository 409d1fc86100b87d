"""Nightly report benchmark: a report over N catalogued runs (default 1,000).

Seeding (not measured): N small staircase runs (about 10 s at 100 Hz, 4 rigs, one run per
rig per ~hour over the last weeks, dead zones with +-5 % noise and a few injected jumps)
written as run MCAPs into the store and catalogued directly (catalog_run), no verdicts.
Then, on a fresh `mrlab.report.run_nightly` each:
  (cold) every run validated (process pool, --workers) and the report written
  (warm) the same date re-run: every verdict cached, only catalog reads and rendering
Target (issue 9): warm under 60 s for 1,000 runs. Prints both times, warm/cold, the
regressions found against the injected ones, and peak RSS of this process and the pool.

Usage: python benchmarks/bench_report.py [--runs N] [--workers W] [--keep DIR]
"""

from __future__ import annotations

import argparse
import resource
import shutil
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import harness as h  # noqa: E402

from mrlab.report import NightlyOptions, run_nightly  # noqa: E402
from mrlab.services import Services  # noqa: E402
from mrlab.settings import Settings  # noqa: E402
from mrlab.store.catalog.runs import catalog_run  # noqa: E402
from mrlab.store.mcap.writer import RunMcapWriter  # noqa: E402
from tests.report.seed import staircase  # noqa: E402

RIGS = ("bench-a", "bench-b", "bench-c", "bench-d")
END = np.datetime64("2026-12-12T23:00:00", "ns").astype(np.int64)
HOUR_NS = 3600 * 10**9


def rss_mb(who: int) -> float:
    return resource.getrusage(who).ru_maxrss / 1024.0


def seed(services: Services, n: int, rng: np.random.Generator) -> set[str]:
    """N runs catalogued without verdicts; returns the ids given an injected dead-zone jump."""
    injected: set[str] = set()
    runs_dir = services.store.runs_dir
    per_rig = -(-n // len(RIGS))
    with services.catalog.session() as s:
        for i in range(n):
            rig = RIGS[i % len(RIGS)]
            k = i // len(RIGS)
            t0 = int(END - (per_rig - k) * 2 * HOUR_NS) + (i % len(RIGS)) * 60 * 10**9
            dz = 0.8e-3 * (1 + 0.05 * rng.uniform(-1, 1))
            if k > 10 and rng.random() < 0.01:  # ~1 %: a jump of +80 % (inside A2, a drift)
                dz *= 1.8
                injected.add(f"run_bench{i:08d}")
            run = staircase(dz, top_mm=9, t0_ns=t0)  # 9.5 s at 100 Hz
            rid = f"run_bench{i:08d}"
            path = runs_dir / f"{rid}.mcap"
            with open(path, "wb") as fh:
                w = RunMcapWriter(fh)
                fields = {f"fields:{t}": ",".join(f.columns) for t, f in run.topics.items()}
                w.add_metadata("mrlab.run", {"rig": rig, "kind": "staircase", **fields})
                w.write_frames(run.topics)
                w.finish()
            catalog_run(s, rid, path, meta={"rig": rig, "kind": "staircase"}, source="simulation",
                        data_dir=services.store.data_dir)
            if i % 200 == 199:
                s.flush()
    return injected


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=None, help="validation processes (default: one per CPU)")
    ap.add_argument("--keep", type=Path, default=None, help="keep the data folder here")
    args = ap.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="mrlab-bench-report-"))
    data = args.keep or tmp / "data"
    services = Services(Settings(data_dir=data, auto_validate=False))
    try:
        t = time.perf_counter()
        injected = seed(services, args.runs, np.random.default_rng(9))
        print(f"seeded {args.runs} runs on {len(RIGS)} rigs in {time.perf_counter() - t:.1f} s (not measured); "
              f"{len(injected)} injected dead-zone jumps")
        opts = NightlyOptions(date="2026-12-13", workers=args.workers)
        t = time.perf_counter()
        cold = run_nightly(services, opts)
        cold_s = time.perf_counter() - t
        rss_cold = rss_mb(resource.RUSAGE_SELF)
        t = time.perf_counter()
        warm = run_nightly(services, opts)
        warm_s = time.perf_counter() - t
        flagged = {g.run_id for g in warm.report.regressions}
        assert len(cold.report.runs) == len(warm.report.runs) == args.runs, "every run must be in both reports"
        assert cold.report.n_validated == args.runs and warm.report.n_validated == 0, "warm must be fully cached"
        sizes = {f: p.stat().st_size / 1e6 for f, p in warm.paths.items()}
        print(f"cold (validate {args.runs} runs + report): {cold_s:8.2f} s  "
              f"[validate {cold.timings_s['validate']:.2f}, build {cold.timings_s['build']:.2f}, "
              f"write {cold.timings_s['write']:.2f}]")
        print(f"warm (cached verdicts + report):         {warm_s:8.2f} s  "
              f"[validate {warm.timings_s['validate']:.2f}, build {warm.timings_s['build']:.2f}, "
              f"write {warm.timings_s['write']:.2f}]   target < 60 s: {'PASS' if warm_s < 60 else 'FAIL'}")
        print(f"warm / cold = {warm_s / cold_s:.3f}  (cold / warm = {cold_s / warm_s:.1f}x)")
        h.emit(f"nightly report of {args.runs} runs, warm (cached verdicts)", "< 60 s",
               f"{warm_s:.2f} s; cold (validating all) {cold_s:.2f} s, {cold_s / warm_s:.1f}x", h.verdict(warm_s, "<", 60), level="kernel")
        print(f"regressions: {len(warm.report.regressions)} flagged; injected {len(injected)}, "
              f"found {len(injected & flagged)}, extra {len(flagged - injected)}")
        kinds = Counter((g.kind, g.check_id) for g in warm.report.regressions)
        print("  by kind and check: " + ", ".join(f"{k} {c}: {n}" for (k, c), n in sorted(kinds.items())))
        print("files: " + ", ".join(f"{f} {mb:.2f} MB" for f, mb in sizes.items()))
        print(f"peak RSS: this process {rss_mb(resource.RUSAGE_SELF):.0f} MB (after cold {rss_cold:.0f} MB), "
              f"largest pool worker {rss_mb(resource.RUSAGE_CHILDREN):.0f} MB")
    finally:
        services.shutdown()
        if args.keep is None:
            shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
