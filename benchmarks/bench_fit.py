"""`mrlab fit` speed on a 10-minute staircase (the A1-A4 protocol stretched to 600 s, 40 ft,
known parameters off nominal): wall and CPU time of the whole fit, and as baseline,
measured in the same run, one forward simulation of the same run (one evaluation of the
fit's model). Prints the fit time against its 60 s budget and the fit/evaluation ratio.

    .venv/bin/python benchmarks/bench_fit.py [--workers 2] [--minutes 10]
    .venv/bin/python benchmarks/bench_fit.py --protocol insertion_steps   # N1/N2/N4 run (~2 min), the operator's
        hand on the insertion handle, insertion seal off nominal: the breakaway's profile scan (twin.profile)
"""

from __future__ import annotations

import argparse
import os
import resource
import time

import harness as h


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--tubing-ft", type=float, default=40.0)
    ap.add_argument("--protocol", choices=("staircase", "insertion_steps"), default="staircase")
    args = ap.parse_args()

    from mrlab.protocols import get_protocol
    from mrlab.sim import load_parameters, simulate
    from mrlab.twin import fit_run
    from mrlab.twin import forward as M
    from mrlab.twin.params import with_values

    nominal = load_parameters()
    if args.protocol == "staircase":
        base = get_protocol("staircase")
        p = base.params
        period = (args.minutes * 60.0 - p["lead_s"] - p["tail_s"]) / (2 * p["n_steps"])
        proto = base.with_params(period_s=period)
        truth = with_values(nominal, {"angulation_coulomb_n": 5.5, "angulation_stiction_n": 7.0,
                                      "angulation_slave_air_m3": 1.5e-6})
        line, what = 0, f"step period {period:.2f} s"
    else:
        proto = get_protocol("insertion_steps")
        truth = with_values(nominal, {"insertion_coulomb_n": 0.08, "insertion_stiction_n": 0.11,
                                      "insertion_slave_air_m3": 0.07e-6})
        line, what = 2, "the operator's hand on the insertion handle"
    run = simulate(proto, tubing_length_m=args.tubing_ft * 0.3048, seed=1, params=truth)
    print(f"{args.protocol}: {proto.duration_s:.0f} s at 1 kHz, {args.tubing_ft:g} ft, {what}; "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}")

    inputs = M.run_inputs(run, nominal)
    M.predict(inputs, nominal, (line,))  # JIT cache load
    t0, c0 = time.perf_counter(), time.process_time()
    M.predict(inputs, nominal, (line,))
    eval_s, eval_cpu = time.perf_counter() - t0, time.process_time() - c0
    print(f"  baseline: one model evaluation (line {line + 1})  {eval_s:7.2f} s wall  {eval_cpu:7.2f} s CPU")

    ch0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0, c0 = time.perf_counter(), time.process_time()
    fit = fit_run(run, params=nominal, workers=args.workers)
    fit_s, fit_cpu = time.perf_counter() - t0, time.process_time() - c0
    ch1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    child_cpu = (ch1.ru_utime + ch1.ru_stime) - (ch0.ru_utime + ch0.ru_stime)
    total_cpu = fit_cpu + child_cpu
    print(f"  fit ({args.workers} workers):                 {fit_s:7.2f} s wall  {total_cpu:7.2f} s CPU "
          f"({fit_cpu:.2f} here, {child_cpu:.2f} in workers); {fit.evaluations} evaluations, {fit.iterations} "
          f"iterations; {fit.message}")
    print(f"  on {args.workers} idle cores this is about {total_cpu / max(args.workers, 1):.1f} s "
          f"(CPU / workers; the wall time above includes waiting for a loaded machine)")
    print(f"  ratio fit / one evaluation: {fit_s / eval_s:.1f}   budget 60 s: {'met' if fit_s < 60 else 'MISSED'} "
          f"({fit_s / 60:.2f} of it)")
    h.emit(f"twin fit of a {proto.duration_s:.0f} s {args.protocol} ({args.workers} workers)", "< 60 s",
           f"{fit_s:.1f} s wall, {total_cpu:.1f} s CPU; {fit_s / eval_s:.1f}x one model evaluation", h.verdict(fit_s, "<", 60), level="kernel")
    for e in fit.estimates:
        if e.kind == "physical" and e.identifiable:
            t = getattr(truth, e.name)
            print(f"    {e.name:28s} true {t:.4g}  fit {e.value:.4g}  95 % [{e.lo:.4g}, {e.hi:.4g}]"
                  f"  {'covered' if e.lo <= t <= e.hi else 'NOT covered'}")


if __name__ == "__main__":
    main()
