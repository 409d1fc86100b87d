#!/usr/bin/env python3
"""Ingest benchmark (issue 2): a 1 kHz, 12-channel CSV ingested end to end into a zstd MCAP,
one message per sample per topic, against two baselines measured in the same run:

  (a) the CSV parse alone with pyarrow;
  (b) the plain per-message loop of the `mcap` package's Writer with protobuf messages
      (timed on a subsample of rows and scaled linearly; stated in the output);
  (c) mrlab's ingest: accept (copy + SHA-256), parse, check, convert, write, catalogue.

Each stage runs in its own process so that its peak RSS is its own. Targets: (c) >= 10x
faster than (b) and within 2x of (a); peak RSS bounded (a 1-hour run under 1 GB).

    .venv/bin/python benchmarks/bench_ingest.py [--minutes 10] [--baseline-fraction 0.1]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from rss import peak_rss_mb  # benchmarks/rss.py: this process's own peak

RATE_HZ = 1000
COLUMNS = [f"{side}_{ax}_mm" for side in ("master", "slave", "motor") for ax in ("q1", "q2", "z")] + [
    f"line{i}_psi" for i in (1, 2, 3)
]


def make_csv(path: Path, rows: int) -> None:
    import pyarrow as pa
    import pyarrow.csv as pc

    rng = np.random.default_rng(0)
    t = np.arange(rows) / RATE_HZ
    cols = {"t_s": t}
    for i, c in enumerate(COLUMNS):
        cols[c] = np.round(10 * np.sin(2 * np.pi * 0.2 * t + i) + rng.normal(0, 0.01, rows), 6)
    block = 200_000
    with pc.CSVWriter(path, pa.schema([(k, pa.float64()) for k in cols])) as w:
        for s in range(0, rows, block):
            w.write_table(pa.table({k: v[s:s + block] for k, v in cols.items()}))


def stage_parse(csv: Path) -> dict:
    import pyarrow.csv as pc

    t0 = time.perf_counter()
    n = 0
    for batch in pc.open_csv(csv, read_options=pc.ReadOptions(block_size=8 << 20)):
        n += batch.num_rows
    return {"seconds": time.perf_counter() - t0, "rows": n}


def stage_mcap_loop(csv: Path, fraction: float) -> dict:
    """The per-message path a rig script would write: protobuf objects, Writer.add_message."""
    import pandas as pd
    from mcap.writer import Writer

    from mrlab.schemas import registry
    from mrlab.units import PSI_PA

    reg = registry()
    df = pd.read_csv(csv, engine="pyarrow")
    rows = max(1, int(len(df) * fraction))
    df = df.iloc[:rows]
    t_ns = (df["t_s"].to_numpy() * 1e9).astype(np.int64)
    topics = {"/master/human/actuators": "master", "/slave/actuators": "slave", "/master/motor/actuators": "motor"}
    out = Path(tempfile.mkdtemp()) / "loop.mcap"
    t0 = time.perf_counter()
    with open(out, "wb") as fh:
        w = Writer(fh)
        w.start()
        ids = {}
        for topic in [*topics, "/lines/pressure"]:
            spec = reg.spec(topic)
            sid = w.register_schema(spec.message, "protobuf", reg.schema_data(spec.message))
            ids[topic] = w.register_channel(topic, "protobuf", sid)
        act = reg.message_class("mrlab.ActuatorState")
        lp = reg.message_class("mrlab.LinePressures")
        cols = {c: df[c].to_numpy() for c in COLUMNS}
        for i in range(rows):
            t = int(t_ns[i])
            for topic, side in topics.items():
                m = act(q1_m=cols[f"{side}_q1_mm"][i] * 1e-3, q2_m=cols[f"{side}_q2_mm"][i] * 1e-3, z_m=cols[f"{side}_z_mm"][i] * 1e-3)
                w.add_message(ids[topic], log_time=t, data=m.SerializeToString(), publish_time=t)
            m = lp(line1_pa=cols["line1_psi"][i] * PSI_PA, line2_pa=cols["line2_psi"][i] * PSI_PA, line3_pa=cols["line3_psi"][i] * PSI_PA)
            w.add_message(ids["/lines/pressure"], log_time=t, data=m.SerializeToString(), publish_time=t)
        w.finish()
    dt = time.perf_counter() - t0
    return {"seconds_measured": dt, "rows_measured": rows, "seconds": dt / fraction, "messages": rows * 4}


def stage_ingest(csv: Path) -> dict:
    from mrlab.ingest.meta import RunMeta
    from mrlab.ingest.pipeline import Ingestor
    from mrlab.store.catalog import Catalog
    from mrlab.store.files import LocalStore

    data = Path(tempfile.mkdtemp()) / "data"
    store = LocalStore(data)
    cat = Catalog(f"sqlite:///{data}/catalog.sqlite")
    ing = Ingestor(cat, store)
    warm = data.parent / "warm.csv"  # a running service has its modules imported: so does (a)
    make_csv(warm, 1000)
    ing.ingest(ing.accept_path(warm), RunMeta(rig="bench", kind="free"))
    t0 = time.perf_counter()
    up = ing.accept_path(csv)
    res = ing.ingest(up, RunMeta(rig="bench", kind="free"))
    dt = time.perf_counter() - t0
    path = store.run_path(res.run_id)
    return {"seconds": dt, "mcap_bytes": path.stat().st_size, "run_id": res.run_id, "mcap": str(path)}


def stage_check(mcap: str) -> dict:
    """The file reads back with the mcap reader (indexed) and message counts add up."""
    from mcap.reader import make_reader

    with open(mcap, "rb") as fh:
        r = make_reader(fh)
        counts = r.get_summary().statistics.channel_message_counts
        n = sum(1 for _ in r.iter_messages(topics=["/lines/pressure"], log_time_order=False))
    return {"messages": sum(counts.values()), "pressure_messages_scanned": n}


def child(stage: str, *args: str) -> dict:
    out = subprocess.run([sys.executable, __file__, "--stage", stage, *args], capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise SystemExit(f"stage {stage} failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--baseline-fraction", type=float, default=0.1)
    ap.add_argument("--stage")
    ap.add_argument("args", nargs="*")
    a = ap.parse_args()
    if a.stage:
        fn = {"parse": stage_parse, "loop": stage_mcap_loop, "ingest": stage_ingest, "check": stage_check}[a.stage]
        extra = [float(a.args[1])] if a.stage == "loop" else []
        res = fn(a.args[0] if a.stage == "check" else Path(a.args[0]), *extra)
        res["peak_rss_mb"] = peak_rss_mb()
        print(json.dumps(res))
        return 0
    rows = int(a.minutes * 60 * RATE_HZ)
    work = Path(tempfile.mkdtemp())
    csv = work / "bench.csv"
    make_csv(csv, rows)
    print(f"CSV: {rows} rows x {len(COLUMNS)} channels + t_s, {csv.stat().st_size / 1e6:.1f} MB")
    a_ = child("parse", str(csv))
    b_ = child("loop", str(csv), str(a.baseline_fraction))
    c_ = child("ingest", str(csv))
    chk = child("check", c_["mcap"])
    msgs = rows * 4
    print(f"(a) pyarrow CSV parse        {a_['seconds']:7.2f} s  {rows / a_['seconds'] / 1e6:6.2f} M rows/s  peak RSS {a_['peak_rss_mb']:7.0f} MB")
    print(f"(b) mcap Writer per message  {b_['seconds']:7.2f} s  {msgs / b_['seconds'] / 1e3:6.0f} k msg/s   peak RSS {b_['peak_rss_mb']:7.0f} MB"
          f"  (timed on {b_['rows_measured']} rows = {a.baseline_fraction:.0%}, scaled)")
    print(f"(c) mrlab ingest end to end  {c_['seconds']:7.2f} s  {msgs / c_['seconds'] / 1e6:6.2f} M msg/s   peak RSS {c_['peak_rss_mb']:7.0f} MB"
          f"  MCAP {c_['mcap_bytes'] / 1e6:.1f} MB, {chk['messages']} messages read back")
    print(f"ratio (b)/(c) = {b_['seconds'] / c_['seconds']:.1f}x  (target >= 10x)")
    print(f"ratio (c)/(a) = {c_['seconds'] / a_['seconds']:.2f}x  (target <= 2x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
