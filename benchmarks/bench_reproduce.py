"""`mrlab reproduce` speed: every protocol at 15, 30, 40 and 45 ft on N Monte Carlo draws
(default 3: 108 simulated runs), on 2 worker processes, against the 10-minute budget; the
baseline measured in the same run is the sum of the task times (the same work serially),
so the ratio is the speed-up the pool gives on this machine.

    .venv/bin/python benchmarks/bench_reproduce.py [--draws 3] [--workers 2]
"""

from __future__ import annotations

import argparse
import os

import harness as h


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--draws", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()

    from mrlab.reproduce import reproduce

    print(f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}")
    rep = reproduce(n_draws=args.draws, workers=args.workers)
    t = rep["timing"]
    # CPU seconds of the tasks in their workers plus this process: the figure a loaded
    # machine does not inflate; over the workers it is about the wall on idle cores
    cpu = t["task_cpu_s_sum"] + t["cpu_s_main"]
    print(f"reproduce: {rep['n_runs']} simulated runs ({len(rep['protocols'])} protocols x {len(rep['lengths_ft'])} "
          f"lengths x {args.draws} draws), {args.workers} workers")
    print(f"  wall {t['wall_s']:.1f} s; baseline (task times summed, serial) {t['task_s_sum']:.1f} s; "
          f"speed-up {t['task_s_sum'] / t['wall_s']:.2f}x")
    print(f"  CPU {cpu:.1f} s (workers and this process): on {args.workers} idle cores about {cpu / args.workers:.0f} s; "
          f"load average now {os.getloadavg()[0]:.1f}")
    print(f"  budget 600 s: {'met' if t['wall_s'] < 600 else 'MISSED'} ({t['wall_s'] / 600:.2f} of it)")
    h.emit(f"reproduce: {rep['n_runs']} simulated runs, {args.workers} workers", "< 600 s",
           f"{t['wall_s']:.1f} s wall; {t['task_s_sum'] / t['wall_s']:.2f}x the serial task time", h.verdict(t["wall_s"], "<", 600), level="kernel")
    print(f"  agreement: {rep['summary']}; errors: {len(rep['errors'])}")
    for r in rep["figures"]:
        if r["agreement"] in ("overlaps", "outside"):
            d = r["simulated"]
            print(f"    {r['agreement']:8s} {r['spec_id']} {r['check_id']} {r['length_ft']:g} ft ({r['role']}): median "
                  f"{d['median']:.4g} [{d['p5']:.4g}, {d['p95']:.4g}] vs band {r['band']}")


if __name__ == "__main__":
    main()
