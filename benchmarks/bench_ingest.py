#!/usr/bin/env python3
"""Ingest as a user meets it: `mrlab ingest run.csv` as a whole process (start to exit,
auto-validation as configured by default) on a 1 kHz, 12-channel CSV, paired and
alternating against two baselines run as whole processes in the same run:

  parse   `pyarrow.csv.read_csv` (multithreaded) of the same file: target ingest <= 2x;
  loop    a plain `mcap` Writer loop writing the same 4 topics and message count (one
          protobuf message per sample per topic, all rows, CSV read with read_csv too):
          target ingest >= 10x faster.

Every process of the pairs runs with a bytecode cache (compiled once, before the pairs), as an
installed mrlab and its libraries run: where PYTHONDONTWRITEBYTECODE=1 is set (this machine's
sandbox) Python would recompile mrlab's own modules at every start (~0.15 CPU s), a cost no
user's install pays. One row reports the ingest without the cache too, for comparison.

Also the peak RSS of the ingest process (wait4), and with `--hour` (default unless
MRLAB_BENCH_QUICK=1) a 1-hour run's ingest: peak RSS < 1 GB, time per minute vs 10 min.
Each ingest gets a fresh data folder; every temp folder is removed.

    .venv/bin/python benchmarks/bench_ingest.py [--minutes 10] [--repeats 5] [--loop-minutes M] [--hour]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
from pathlib import Path

import harness as h

RATE_HZ = 1000
COLUMNS = [f"{side}_{ax}_mm" for side in ("master", "slave", "motor") for ax in ("q1", "q2", "z")] + [
    f"line{i}_psi" for i in (1, 2, 3)
]
TOPICS = {"/master/human/actuators": "master", "/slave/actuators": "slave", "/master/motor/actuators": "motor"}


def make_csv(path: Path, rows: int) -> None:
    import numpy as np
    import pyarrow as pa
    import pyarrow.csv as pc

    rng = np.random.default_rng(0)
    block = 200_000
    names = ["t_s", *COLUMNS]
    with pc.CSVWriter(path, pa.schema([(k, pa.float64()) for k in names])) as w:
        for s in range(0, rows, block):
            t = np.arange(s, min(rows, s + block)) / RATE_HZ
            cols = {"t_s": t}
            for i, c in enumerate(COLUMNS):
                cols[c] = np.round(10 * np.sin(2 * np.pi * 0.2 * t + i) + rng.normal(0, 0.01, t.size), 6)
            w.write_table(pa.table(cols))


def stage_parse(csv: Path) -> None:
    """The baseline a user would reach for: read the whole CSV, multithreaded."""
    import pyarrow.csv as pc

    pc.read_csv(csv)


def stage_loop(csv: Path, out: Path) -> None:
    """A rig script's plain conversion: read the CSV, one protobuf message per sample per
    topic through mcap's Writer (zstd chunks, its defaults)."""
    import numpy as np
    import pyarrow.csv as pc
    from mcap.writer import Writer

    from mrlab.schemas import registry
    from mrlab.units import PSI_PA

    reg = registry()
    tab = pc.read_csv(csv)
    cols = {c: tab.column(c).to_numpy() for c in ["t_s", *COLUMNS]}
    t_ns = (cols["t_s"] * 1e9).astype(np.int64)
    act = reg.message_class("mrlab.ActuatorState")
    lp = reg.message_class("mrlab.LinePressures")
    with open(out, "wb") as fh:
        w = Writer(fh)
        w.start()
        ids = {}
        for topic in [*TOPICS, "/lines/pressure"]:
            spec = reg.spec(topic)
            sid = w.register_schema(spec.message, "protobuf", reg.schema_data(spec.message))
            ids[topic] = w.register_channel(topic, "protobuf", sid)
        for i in range(t_ns.size):
            t = int(t_ns[i])
            for topic, side in TOPICS.items():
                m = act(q1_m=cols[f"{side}_q1_mm"][i] * 1e-3, q2_m=cols[f"{side}_q2_mm"][i] * 1e-3,
                        z_m=cols[f"{side}_z_mm"][i] * 1e-3)
                w.add_message(ids[topic], log_time=t, data=m.SerializeToString(), publish_time=t)
            m = lp(line1_pa=cols["line1_psi"][i] * PSI_PA, line2_pa=cols["line2_psi"][i] * PSI_PA,
                   line3_pa=cols["line3_psi"][i] * PSI_PA)
            w.add_message(ids["/lines/pressure"], log_time=t, data=m.SerializeToString(), publish_time=t)
        w.finish()


def ingest_argv(csv: Path) -> list[str]:
    return [h.tool("mrlab"), "ingest", str(csv), "--rig", "bench", "--kind", "free", "--json"]


def ingest_once(csv: Path, work: Path, i: int, env: dict[str, str] | None = None) -> h.Proc:
    """One `mrlab ingest` into a fresh data folder (removed after)."""
    import json
    import shutil

    data = work / f"data{i}"
    try:
        p = h.run_process(ingest_argv(csv), env={"MRLAB_DATA_DIR": str(data), **(env or {})})
        reply = json.loads(p.stdout)
        expect = _ROWS[csv] * 4
        got = sum(c["message_count"] for c in reply["run"]["channels"])
        if got != expect:
            raise SystemExit(f"ingest wrote {got} messages, expected {expect}")
        return p
    finally:
        shutil.rmtree(data, ignore_errors=True)


_ROWS: dict[Path, int] = {}  # rows of each CSV made


def bytecode_cache(work: Path) -> dict[str, str]:
    """Let every child process keep compiled bytecode (in a folder of `work`, removed with
    it) and return the environment that had it off, for the comparison row."""
    off = {"PYTHONDONTWRITEBYTECODE": os.environ.pop("PYTHONDONTWRITEBYTECODE", "1"),
           "PYTHONPYCACHEPREFIX": ""}  # empty: unset for Python (the libraries' own __pycache__ is read)
    os.environ["PYTHONPYCACHEPREFIX"] = str(work / "pycache")
    return off

def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--loop-minutes", type=float, help="CSV length of the Writer-loop pairs (default: --minutes; 2 quick)")
    ap.add_argument("--hour", action=argparse.BooleanOptionalAction, default=None, help="also the 1-hour ingest")
    ap.add_argument("--stage", choices=["make", "parse", "loop"])
    ap.add_argument("args", nargs="*")
    a = ap.parse_args()
    if a.stage == "make":
        make_csv(Path(a.args[0]), int(a.args[1]))
        return 0
    if a.stage == "parse":
        stage_parse(Path(a.args[0]))
        return 0
    if a.stage == "loop":
        stage_loop(Path(a.args[0]), Path(a.args[1]))
        return 0
    hour = (not h.quick()) if a.hour is None else a.hour
    loop_minutes = a.loop_minutes or (min(2.0, a.minutes) if h.quick() else a.minutes)
    print(f"bench_ingest: {h.load()}")
    with h.tempdir() as work:
        def csv_of(minutes: float) -> Path:
            rows = int(minutes * 60 * RATE_HZ)
            path = work / f"run_{minutes:g}min.csv"
            h.run_process(h.python(__file__, "--stage", "make", str(path), str(rows)))
            _ROWS[path] = rows
            print(f"  CSV {minutes:g} min: {rows} rows x {len(COLUMNS) + 1} columns, {path.stat().st_size / 1e6:.1f} MB")
            return path

        no_cache = bytecode_cache(work)
        csv = csv_of(a.minutes)
        warm = csv_of(0.05)  # one ingest, parse and loop compile what the pairs import
        ingest_once(warm, work, -1)
        h.run_process(h.python(__file__, "--stage", "parse", str(warm)))
        h.run_process(h.python(__file__, "--stage", "loop", str(warm), str(work / "warm.mcap")))
        rss: list[float] = []
        cpu: dict[str, list[float]] = {"ingest": [], "parse": [], "ingest2": [], "loop": []}

        def target(i: int) -> float:
            p = ingest_once(csv, work, i)
            rss.append(p.peak_rss_mb)
            cpu["ingest"].append(p.cpu_s)
            return p.seconds

        def parse(i: int) -> float:
            p = h.run_process(h.python(__file__, "--stage", "parse", str(csv)))
            cpu["parse"].append(p.cpu_s)
            return p.seconds

        def cpu_text(a_: str, b_: str) -> str:
            """CPU seconds (user + system) of both sides and their paired ratio: steadier than
            wall time on a shared machine."""
            r = [x / y for x, y in zip(cpu[a_], cpu[b_], strict=True)]
            return (f"CPU {statistics.median(cpu[a_]):.2f} s vs {statistics.median(cpu[b_]):.2f} s, "
                    f"CPU ratio {statistics.median(r):.2f}x ({min(r):.2f}-{max(r):.2f})")

        p = h.paired(target, parse, a.repeats)
        print(f"  mrlab ingest {statistics.median(p.target_s):.2f} s median, read_csv process {statistics.median(p.baseline_s):.2f} s")
        h.ratio_row(f"`mrlab ingest` {a.minutes:g}-min 1 kHz CSV / `read_csv` process", p, "<=", 2.0,
                    measured=f"wall {statistics.median(p.target_s):.2f} s vs {statistics.median(p.baseline_s):.2f} s; "
                             + cpu_text("ingest", "parse"))
        h.emit(f"`mrlab ingest` {a.minutes:g}-min peak RSS", "(reported)", f"{statistics.median(rss):.0f} MB median", "-")
        cold = [ingest_once(csv, work, 200 + i, env=no_cache) for i in range(3)]
        h.emit(f"`mrlab ingest` {a.minutes:g}-min without a bytecode cache (PYTHONDONTWRITEBYTECODE=1, 3 runs)",
               "(reported)", f"wall {statistics.median(p.seconds for p in cold):.2f} s, "
               f"CPU {statistics.median(p.cpu_s for p in cold):.2f} s (with the cache: "
               f"{statistics.median(cpu['ingest']):.2f} s)", "-")

        lcsv = csv if loop_minutes == a.minutes else csv_of(loop_minutes)
        out = work / "loop.mcap"
        def ingest2(i: int) -> float:
            p = ingest_once(lcsv, work, 100 + i)
            cpu["ingest2"].append(p.cpu_s)
            return p.seconds

        def loop(i: int) -> float:
            p = h.run_process(h.python(__file__, "--stage", "loop", str(lcsv), str(out)))
            out.unlink(missing_ok=True)
            cpu["loop"].append(p.cpu_s)
            return p.seconds

        lt = h.paired(ingest2, loop, a.repeats)
        msgs = _ROWS[lcsv] * 4
        print(f"  plain Writer loop {statistics.median(lt.baseline_s):.2f} s ({msgs / statistics.median(lt.baseline_s) / 1e3:.0f} k msg/s), "
              f"ingest {statistics.median(lt.target_s):.2f} s, {msgs} messages")
        h.ratio_row(f"`mrlab ingest` vs plain mcap Writer loop ({loop_minutes:g} min, {msgs} msgs, both processes)", lt,
                    ">=", 10.0, invert=True,
                    measured=f"loop {msgs / statistics.median(lt.baseline_s) / 1e3:.0f} k msg/s; " + cpu_text("loop", "ingest2"))
        if hour:
            hcsv = csv_of(60.0)
            hp = ingest_once(hcsv, work, 999)
            hb = h.run_process(h.python(__file__, "--stage", "parse", str(hcsv)))
            h.emit("`mrlab ingest` 1-hour peak RSS (with auto-validation)", "< 1000 MB", f"{hp.peak_rss_mb:.0f} MB",
                   h.verdict(hp.peak_rss_mb, "<", 1000))
            per_min = hp.seconds / 60 / (statistics.median(p.target_s) / a.minutes)
            h.emit("`mrlab ingest` 1-hour time per minute / 10-min's", "<= 1.2x", f"{per_min:.2f}x ({hp.seconds:.1f} s; "
                   f"read_csv {hb.seconds:.1f} s, ratio {hp.seconds / hb.seconds:.2f}x)", h.verdict(per_min, "<=", 1.2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
