#!/usr/bin/env python3
"""`make bench`: run every benchmark, collect the rows they emit (harness.emit) and print
one table (figure, target, measured, median ratio and min-max of the paired ratios, verdict,
level: end to end or kernel, the 1-minute load average when the row was measured), with
the machine and its load before and after.
`--quick` (MRLAB_BENCH_QUICK=1, the default of `make bench`) skips the 1-hour cases and
uses shorter repeats where a benchmark offers them; `--out FILE` also writes the table as
Markdown (docs/performance.md holds the latest).

    .venv/bin/python benchmarks/run_all.py [--quick | --full] [--only ingest,startup] [--out docs/performance.md]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
# the end-to-end benchmarks first (harness rows), then the kernel ones
ORDER = ["startup", "ingest", "validate_cli", "rrd_service", "uploads", "validate", "replay", "session", "mcap", "sim",
         "kinematics", "fanout", "live_safety", "report", "snr", "acr"]
FILES = {"uploads": "load_uploads.py"}  # benchmarks not named bench_<name>.py
# quick mode: bounded arguments for the benchmarks that take no MRLAB_BENCH_QUICK (kernel figures)
QUICK_ARGS = {"report": ["--runs", "100"], "fanout": ["--runs", "10"], "session": ["--seconds", "10"],
              "kinematics": ["--samples", "200000", "--skip-map"], "validate": ["--kinds", "staircase,chirp", "--repeat", "1"],
              "mcap": ["--repeat", "5"], "replay": ["--minutes", "10", "--baseline-seconds", "5"]}


def _path(name: str) -> Path:
    return HERE / FILES.get(name, f"bench_{name}.py")


def machine() -> str:
    la = os.getloadavg()
    up = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    return (f"{platform.node()} ({platform.machine()}, Python {platform.python_version()}), nproc {os.cpu_count()}, "
            f"load average {la[0]:.2f} {la[1]:.2f} {la[2]:.2f}; uptime: {up}")


def _ratio(r: dict) -> tuple[str, str]:
    """(median, min-max) of a row's paired ratios, '-' for a row without pairs."""
    if r.get("ratio") is None:
        return "-", "-"
    return f"{r['ratio']:.2f}x", f"{r['ratio_min']:.2f}-{r['ratio_max']:.2f} ({r.get('pairs', '?')} pair{'' if r.get('pairs') == 1 else 's'})"


def table(rows: list[dict]) -> str:
    """One Markdown table of every row: end-to-end rows first, then the kernel rows."""
    out = ["| figure | target | measured | median ratio | min-max | verdict | level | load |",
           "|---|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: r.get("level") == "kernel"):  # stable: each benchmark's order kept
        note = f" ({r['note']})" if r.get("note") else ""
        med, span = _ratio(r)
        out.append(f"| {r['figure']}{note} | {r['target']} | {r['measured']} | {med} | {span} | {r['verdict']} | "
                   f"{r['level']} | {r.get('load', '-')} |")
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser()
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--quick", action="store_true", default=True)
    g.add_argument("--full", action="store_true")
    ap.add_argument("--only", help="comma list of benchmark names (bench_<name>.py)")
    ap.add_argument("--out", type=Path)
    a = ap.parse_args()
    names = [n for n in ORDER if _path(n).exists()]
    names += sorted(p.stem.removeprefix("bench_") for p in HERE.glob("bench_*.py") if p.stem.removeprefix("bench_") not in names)
    if a.only:
        names = [n for n in names if n in a.only.split(",")]
    before = machine()
    rows: list[dict] = []
    failed: list[str] = []
    with tempfile.TemporaryDirectory(prefix="mrlab-bench-rows-") as d:
        for n in names:
            path = Path(d) / f"{n}.jsonl"
            env = {**os.environ, "MRLAB_BENCH_ROWS": str(path), "MRLAB_BENCH_QUICK": "0" if a.full else "1"}
            t0 = time.perf_counter()
            print(f"== bench_{n}", flush=True)
            extra = [] if a.full else QUICK_ARGS.get(n, [])
            rc = subprocess.run([sys.executable, str(_path(n)), *extra], env=env, cwd=HERE).returncode
            got = [json.loads(ln) for ln in path.read_text().splitlines()] if path.exists() else []
            if rc != 0:
                failed.append(n)
                got.append({"figure": f"bench_{n}", "target": "runs", "measured": f"exit {rc}", "verdict": "ERROR",
                            "level": "-"})
            elif not got:  # every benchmark emits rows (harness.emit): one that printed none is an error
                failed.append(n)
                got.append({"figure": f"bench_{n}", "target": "rows", "measured": "no rows emitted", "verdict": "ERROR",
                            "level": "-"})
            print(f"   ({time.perf_counter() - t0:.0f} s)", flush=True)
            rows += got
    text = (f"Machine before: {before}\n\nMachine after: {machine()}\n\n"
            f"Mode: {'full' if a.full else 'quick (MRLAB_BENCH_QUICK=1: no 1-hour cases)'}\n\n{table(rows)}\n")
    print("\n" + text)
    if a.out:
        head = a.out.read_text().split("<!-- table -->")[0] if a.out.exists() else "# Performance\n\n"
        a.out.write_text(f"{head}<!-- table -->\n{text}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
