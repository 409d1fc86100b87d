#!/usr/bin/env python3
"""Start-up as a user times it: `mrlab --help`, `mrlab runs ls` and a cached
`mrlab validate RUN` as whole processes (target < 0.5 s each), paired and alternating
with the bare interpreter start (`python -c pass`) in the same run. Prints wall and CPU
seconds (CPU is less sensitive to a shared machine's load), and checks with
`python -X importtime` that a cached verdict loads no scipy and no validation checks.

    .venv/bin/python benchmarks/bench_startup.py [--repeats 7]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

import harness as h

HERE = Path(__file__).resolve().parent


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7)
    a = ap.parse_args()
    print(f"bench_startup: {h.load()}")
    mrlab = h.tool("mrlab")
    with h.tempdir() as work:
        env = {"MRLAB_DATA_DIR": str(work / "data")}
        csv = work / "one_minute.csv"
        h.run_process(h.python(str(HERE / "bench_ingest.py"), "--stage", "make", str(csv), "60000"))
        reply = json.loads(h.run_process([mrlab, "ingest", str(csv), "--rig", "bench", "--kind", "free", "--json"],
                                         env=env).stdout)
        rid = reply["run_id"]
        h.run_process([mrlab, "validate", rid], env=env)  # fills the cache (auto-validation may have)
        cases = {"`mrlab --help`": [mrlab, "--help"], "`mrlab runs ls`": [mrlab, "runs", "ls"],
                 "cached `mrlab validate`": [mrlab, "validate", rid]}
        for name, argv in cases.items():
            h.run_process(argv, env=env)  # warm the page cache and the .pyc files
            cpu: list[float] = []

            def target(i: int, argv=argv, cpu=cpu) -> float:
                p = h.run_process(argv, env=env)
                cpu.append(p.cpu_s)
                return p.seconds

            p = h.paired(target, lambda i: h.run_process(h.python("-c", "pass")).seconds, a.repeats)
            wall = statistics.median(p.target_s)
            h.emit(f"{name} start to exit", "< 0.5 s",
                   f"{wall:.2f} s median ({min(p.target_s):.2f}-{max(p.target_s):.2f}), CPU {statistics.median(cpu):.2f} s; "
                   f"bare interpreter {statistics.median(p.baseline_s):.3f} s", h.verdict(wall, "<", 0.5))
        err = subprocess.run(h.python("-X", "importtime", "-m", "mrlab.cli.main", "validate", rid),
                             env={**os.environ, **env}, capture_output=True, text=True, check=True).stderr
        mods = [ln.rsplit("|", 1)[-1].strip() for ln in err.splitlines() if ln.startswith("import time:")]
        heavy = sorted({m.split(".")[0] for m in mods if m.split(".")[0] in ("scipy", "pandas", "rerun", "matplotlib")})
        checks = [m for m in mods if m.startswith("mrlab.validate.checks")]
        h.emit("cached `mrlab validate`: analysis stack imported", "none",
               f"{', '.join(heavy) or 'no scipy/pandas/rerun'}; {len(checks)} check modules; {len(mods)} modules in all",
               "PASS" if not heavy else "FAIL")
    return 0


if __name__ == "__main__":
    sys.exit(main())
