"""`mrlab --help` start-up: the lazy click CLI against the imports the argparse CLI made
before listing its commands (every command module eagerly, `mrlab.accuracy` pulling in the
validation stack with scipy), measured in the same run. Prints seconds and the ratio."""

from __future__ import annotations

import statistics
import subprocess
import sys
import time

import harness as h

EAGER = "import mrlab.accuracy.runner, mrlab.services, mrlab.protocols, mrlab.kinematics"
RUNS = 3


def timed(args: list[str]) -> float:
    best = []
    for _ in range(RUNS):
        t0 = time.perf_counter()
        subprocess.run(args, check=True, capture_output=True)
        best.append(time.perf_counter() - t0)
    return statistics.median(best)


def main() -> int:
    lazy = timed([sys.executable, "-m", "mrlab.cli.main", "--help"])
    eager = timed([sys.executable, "-c", EAGER])
    print(f"mrlab --help (lazy click CLI):              {lazy:.2f} s (median of {RUNS})")
    print(f"eager imports of the argparse CLI (baseline): {eager:.2f} s (median of {RUNS})")
    print(f"ratio baseline / lazy: {eager / lazy:.1f}x")
    h.emit("`mrlab --help` (lazy click CLI) vs the argparse CLI's eager imports", "(reported)",
           f"{eager / lazy:.1f}x faster ({lazy:.2f} s vs {eager:.2f} s, medians of {RUNS}, not paired)", "-", level="kernel")
    return 0


if __name__ == "__main__":
    sys.exit(main())
