#!/usr/bin/env python3
"""Validation as a user meets it: `mrlab validate RUN --force` as a whole process on an
ingested 10-minute, 1 kHz run (target < 2 s), paired and alternating with the floor of
reading that run's columns in a process (`load_run`); with the 1-hour case (default
unless MRLAB_BENCH_QUICK=1) its peak RSS (target < 1 GB) and its time per minute against
the 10-minute run's (proportional to the length: <= 1.2x).

    .venv/bin/python benchmarks/bench_validate_cli.py [--minutes 10] [--repeats 5] [--hour]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

import harness as h

HERE = Path(__file__).resolve().parent
READ = "import sys; from mrlab.store.runfile import load_run; load_run(sys.argv[1])"


def ingested(work: Path, minutes: float) -> tuple[dict[str, str], str, str]:
    """(env, run id, MCAP path) of a fresh data folder holding one ingested CSV run."""
    csv = work / f"run_{minutes:g}.csv"
    h.run_process(h.python(str(HERE / "bench_ingest.py"), "--stage", "make", str(csv), str(int(minutes * 60_000))))
    env = {"MRLAB_DATA_DIR": str(work / f"data_{minutes:g}"), "MRLAB_AUTO_VALIDATE": "0"}
    reply = json.loads(h.run_process([h.tool("mrlab"), "ingest", str(csv), "--rig", "bench", "--kind", "free", "--json"],
                                     env=env).stdout)
    csv.unlink()
    rid = reply["run_id"]
    return env, rid, str(Path(env["MRLAB_DATA_DIR"]) / "runs" / f"{rid}.mcap")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--hour", action=argparse.BooleanOptionalAction, default=None)
    a = ap.parse_args()
    hour = (not h.quick()) if a.hour is None else a.hour
    print(f"bench_validate_cli: {h.load()}")
    with h.tempdir() as work:
        env, rid, mcap = ingested(work, a.minutes)
        validate = [h.tool("mrlab"), "validate", rid, "--force"]
        _validate(validate, env)  # warm
        rss: list[float] = []

        def target(i: int) -> float:
            p = _validate(validate, env)
            rss.append(p.peak_rss_mb)
            return p.seconds

        p = h.paired(target, lambda i: h.run_process(h.python("-c", READ, mcap)).seconds, a.repeats)
        wall = statistics.median(p.target_s)
        h.emit(f"`mrlab validate --force` {a.minutes:g}-min run", "< 2 s",
               f"{wall:.2f} s median ({min(p.target_s):.2f}-{max(p.target_s):.2f}), peak RSS {statistics.median(rss):.0f} MB",
               h.verdict(wall, "<", 2.0))
        h.ratio_row(f"`mrlab validate --force` / reading the run (`load_run` process), {a.minutes:g} min", p, "<=", 3.0,
                    note="the read is the floor; a bar set here, the issue names none")
        if hour:
            henv, hrid, _ = ingested(work, 60.0)
            hp = _validate([h.tool("mrlab"), "validate", hrid, "--force"], henv)
            h.emit("`mrlab validate --force` 1-hour run peak RSS", "< 1000 MB", f"{hp.peak_rss_mb:.0f} MB ({hp.seconds:.1f} s)",
                   h.verdict(hp.peak_rss_mb, "<", 1000))
            per_min = (hp.seconds / 60) / (wall / a.minutes)
            h.emit("`mrlab validate --force` 1-hour time per minute / 10-min's", "<= 1.2x", f"{per_min:.2f}x",
                   h.verdict(per_min, "<=", 1.2))
    return 0


def _validate(argv: list[str], env: dict[str, str]) -> h.Proc:
    """A validation exits 1 on a failing verdict: that is a result, not an error."""
    try:
        return h.run_process(argv, env=env)
    except RuntimeError as exc:
        if " exited 1:" in str(exc).splitlines()[0]:
            raise SystemExit(f"validation failed on the generated run: {exc}") from None
        raise


if __name__ == "__main__":
    sys.exit(main())
