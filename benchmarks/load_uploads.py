#!/usr/bin/env python3
"""Load test (issues 10, 17): concurrent uploads of 10 MB logs while readers query, against
a real `mrlab serve` on loopback. Bounded: a fixed number of requests, a time limit.

Checks that no run is lost or duplicated (every upload answers 201/202, the catalog
holds exactly one run per distinct file, each with all its samples; re-uploads give the
same run) and prints latency percentiles for uploads and reads. The baseline, measured in
the same run: topic-window reads on the idle server (one run stored, nothing uploading);
the figure: the same reads during the uploads, p50/p99 and the ratio of p99s. Uploads
come from one token per rig (as in the lab), so the per-token limits admit them; a 429 is
retried after its Retry-After and counted. Server RSS: fresh, peak, and idle after.

    .venv/bin/python benchmarks/load_uploads.py [--uploads 20] [--mb 10] [--readers 4] [--rigs 5]
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import harness
import httpx
import numpy as np
import psutil

ROOT = Path(__file__).resolve().parents[1]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def make_csv(path: Path, mb: float, seed: int) -> int:
    import pyarrow as pa
    import pyarrow.csv as pc

    rows = int(mb * 1e6 / 94)  # ~94 bytes per row for 9 channels at this precision
    rng = np.random.default_rng(seed)
    t = np.arange(rows) / 1000.0
    cols = {"t_s": t}
    for side in ("master", "slave", "motor"):
        for ax in ("q1", "q2", "z"):
            cols[f"{side}_{ax}_mm"] = np.round(rng.normal(0, 10, rows), 6)
    pc.write_csv(pa.table(cols), path)
    return rows


def pct(xs: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(xs) * 1e3, q)) if xs else float("nan")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--uploads", type=int, default=20)
    ap.add_argument("--mb", type=float, default=10.0)
    ap.add_argument("--readers", type=int, default=4)
    ap.add_argument("--timeout-s", type=float, default=600.0)
    ap.add_argument("--rigs", type=int, default=5, help="upload tokens the uploads are spread over")
    ap.add_argument("--idle-s", type=float, default=8.0, help="seconds of idle topic-window reads (baseline)")
    ap.add_argument("--workers", type=int, default=None, help="MRLAB_INGEST_WORKERS for the server")
    ap.add_argument("--nice", type=int, default=None, help="MRLAB_INGEST_NICE for the server")
    ap.add_argument("--processes", choices=("true", "false"), default=None,
                    help="MRLAB_INGEST_PROCESSES for the server (default: the service's own, worker processes)")
    ap.add_argument("--validate", action="store_true", help="automatic validation on (the service's default)")
    a = ap.parse_args()

    work = Path(tempfile.mkdtemp(prefix="mrlab-load-"))
    data = work / "data"
    files = []
    for i in range(a.uploads):
        p = work / f"log{i}.csv"
        files.append((p, make_csv(p, a.mb, i)))
    port = free_port()
    env = {**os.environ, "MRLAB_DATA_DIR": str(data), "MRLAB_PORT": str(port),
           "MRLAB_AUTO_VALIDATE": "true" if a.validate else "false"}
    if a.processes:
        env["MRLAB_INGEST_PROCESSES"] = a.processes
    if a.workers:
        env["MRLAB_INGEST_WORKERS"] = str(a.workers)
    if a.nice is not None:
        env["MRLAB_INGEST_NICE"] = str(a.nice)
    seed_path = work / "seed.csv"
    make_csv(seed_path, 2.0, 999)
    server = subprocess.Popen([sys.executable, "-m", "mrlab.cli.main", "serve"], env=env, cwd=ROOT,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    base = f"http://127.0.0.1:{port}"
    try:
        harness.wait_healthy(base, 120)
        token = (data / "admin-token").read_text().strip()
        h = {"Authorization": f"Bearer {token}"}
        rig_h = []
        for k in range(a.rigs):
            t = httpx.post(f"{base}/api/v1/tokens", headers=h, json={"name": f"rig-{k}", "scopes": ["read", "upload"]})
            rig_h.append({"Authorization": f"Bearer {t.json()['token']}"})
        up_lat, read_lat, win_lat, errors, retried = [], [], [], [], [0]
        stop = threading.Event()
        peak_rss = [0]
        proc = psutil.Process(server.pid)
        rss_fresh = proc.memory_info().rss
        with open(seed_path, "rb") as fh:
            seed = httpx.post(f"{base}/api/v1/runs", headers=h, data={"rig": "seed"},
                              files={"file": ("seed.csv", fh, "text/csv")}, timeout=a.timeout_s).json()["run"]["id"]
        rss_seeded = proc.memory_info().rss  # the ingest code and its libraries loaded

        def window(c: httpx.Client, rid: str, into: list) -> None:
            t0 = time.perf_counter()
            w = c.get(f"{base}/api/v1/runs/{rid}/topics/slave/actuators",
                      params={"start": 10, "end": 11, "max_points": 500})
            into.append(time.perf_counter() - t0)
            if w.status_code != 200:
                errors.append(f"window: {w.status_code} {w.text[:200]}")

        idle_lat: list[float] = []
        with httpx.Client(headers=h, timeout=30) as c:
            t_end = time.perf_counter() + a.idle_s
            while time.perf_counter() < t_end:
                window(c, seed, idle_lat)
                time.sleep(0.02)

        def upload(i: int) -> dict:
            path, rows = files[i % len(files)]
            t0 = time.perf_counter()
            while True:
                with open(path, "rb") as fh:
                    r = httpx.post(f"{base}/api/v1/runs", headers=rig_h[i % len(rig_h)], data={"rig": f"rig-{i % 4}"},
                                   files={"file": (path.name, fh, "text/csv")}, timeout=a.timeout_s)
                if r.status_code not in (429, 503):  # per-token limit, or the ingest queue full: nothing stored
                    break
                retried[0] += 1
                time.sleep(float(r.headers.get("Retry-After", "1")))
            up_lat.append(time.perf_counter() - t0)
            if r.status_code not in (200, 201, 202):
                errors.append(f"upload {i}: {r.status_code} {r.text[:200]}")
                return {}
            return r.json()

        def reader() -> None:
            with httpx.Client(headers=h, timeout=30) as c:
                while not stop.is_set():
                    t0 = time.perf_counter()
                    r = c.get(f"{base}/api/v1/runs", params={"limit": 50})
                    read_lat.append(time.perf_counter() - t0)
                    if r.status_code != 200:
                        errors.append(f"list: {r.status_code}")
                        continue
                    items = r.json()["items"]
                    if items:
                        window(c, items[len(read_lat) % len(items)]["id"], win_lat)
                    time.sleep(0.02)

        def watch_rss() -> None:
            while not stop.is_set():
                try:
                    kids = sum(k.memory_info().rss for k in proc.children(recursive=True))  # ingest workers
                    peak_rss[0] = max(peak_rss[0], proc.memory_info().rss + kids)
                except psutil.Error:
                    return
                time.sleep(0.1)

        threads = [threading.Thread(target=reader) for _ in range(a.readers)] + [threading.Thread(target=watch_rss)]
        for t in threads:
            t.start()
        t_start = time.perf_counter()
        with cf.ThreadPoolExecutor(a.uploads) as pool:
            results = list(pool.map(upload, range(a.uploads)))
            again = list(pool.map(upload, range(min(4, a.uploads))))  # re-uploads: same runs
        wall = time.perf_counter() - t_start
        stop.set()
        for t in threads:
            t.join()

        time.sleep(5.0)  # idle: what the server keeps once the uploads are done
        rss_idle = proc.memory_info().rss
        runs = httpx.get(f"{base}/api/v1/runs", headers=h, params={"limit": 500}).json()
        runs["items"] = [r for r in runs["items"] if r["id"] != seed]
        runs["total"] -= 1
        ids = [r["id"] for r in runs["items"]]
        counts = {r["id"]: min(c["message_count"] for c in r["channels"]) for r in runs["items"]}
        expected = {res["run"]["id"]: files[i][1] for i, res in enumerate(results) if res.get("run")}
        lost = [i for i, res in enumerate(results) if not res.get("run")]
        wrong = [rid for rid, n in expected.items() if counts.get(rid) != n]
        dup = len(ids) != len(set(ids)) or runs["total"] != a.uploads
        same = all(x.get("run", {}).get("id") == results[i]["run"]["id"] and x.get("created") is False
                   for i, x in enumerate(again))
        mb_total = sum(p.stat().st_size for p, _ in files) / 1e6
        print(f"{a.uploads} concurrent uploads of {a.mb:.0f} MB ({mb_total:.0f} MB) with {a.readers} readers: "
              f"{wall:.1f} s wall, {mb_total / wall:.1f} MB/s")
        print(f"upload latency ms  p50 {pct(up_lat, 50):8.0f}  p90 {pct(up_lat, 90):8.0f}  p99 {pct(up_lat, 99):8.0f}  max {max(up_lat) * 1e3:8.0f}")
        print(f"list latency ms    p50 {pct(read_lat, 50):8.1f}  p90 {pct(read_lat, 90):8.1f}  p99 {pct(read_lat, 99):8.1f}  "
              f"max {max(read_lat) * 1e3 if read_lat else float('nan'):8.1f}  ({len(read_lat)} reads)")
        print(f"topic window ms    idle p50 {pct(idle_lat, 50):7.1f}  p99 {pct(idle_lat, 99):7.1f}  ({len(idle_lat)} reads, baseline)")
        print(f"topic window ms    load p50 {pct(win_lat, 50):7.1f}  p99 {pct(win_lat, 99):7.1f}  ({len(win_lat)} reads); "
              f"p99 ratio load/idle {pct(win_lat, 99) / pct(idle_lat, 99):.1f}")
        print(f"catalog: {runs['total']} runs; lost {len(lost)}, duplicated {dup}, wrong sample counts {len(wrong)}, "
              f"re-uploads gave the same runs: {same}; errors {len(errors)}; 429/503s retried {retried[0]}")
        print(f"server RSS MB: fresh {rss_fresh / 2**20:.0f}, after one 2 MB upload {rss_seeded / 2**20:.0f}, "
              f"peak {peak_rss[0] / 2**20:.0f}, "
              f"idle 5 s after the uploads {rss_idle / 2**20:.0f}")
        for e in errors[:10]:
            print("  ", e)
        ok = not lost and not dup and not wrong and same and not errors
        p99 = pct(win_lat, 99) / 1e3
        mode = (f"ingest in {'worker processes' if a.processes != 'false' else 'threads'}, "
                f"validation {'on' if a.validate else 'off'}")
        harness.emit(f"topic window p99 during {a.uploads} concurrent {a.mb:g} MB uploads (REST, `mrlab serve`; {mode})", "< 0.5 s",
                     f"{p99:.2f} s (p50 {pct(win_lat, 50) / 1e3:.2f} s, {len(win_lat)} reads); idle p99 "
                     f"{pct(idle_lat, 99) / 1e3:.3f} s, ratio {pct(win_lat, 99) / pct(idle_lat, 99):.1f}x; "
                     f"lost {len(lost)}, errors {len(errors)}, 429/503 retried {retried[0]}",
                     harness.verdict(p99, "<", 0.5) if ok else "FAIL", ratios=[pct(win_lat, 99) / pct(idle_lat, 99)])
        harness.emit(f"{a.uploads} concurrent {a.mb:g} MB uploads ({mode}): upload latency p99 / wall", "(reported)",
                     f"p99 {pct(up_lat, 99) / 1e3:.1f} s, all done in {wall:.1f} s ({mb_total / wall:.1f} MB/s); "
                     f"server peak RSS (workers included) {peak_rss[0] / 2**20:.0f} MB", "-")
        print("OK" if ok else "FAILED")
        return 0 if ok else 1
    finally:
        server.terminate()
        try:
            server.wait(20)
        except subprocess.TimeoutExpired:
            server.kill()
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
