#!/usr/bin/env python3
"""`.rrd` on the service path, as a viewer meets it: `GET /api/v1/runs/{id}/rrd` of an
ingested 10-minute, 1 kHz run on a running `mrlab serve` (loopback), whole response read.

  uncached  the export on a miss (the cache folder emptied before each call): < 3 s,
            paired and alternating with `GET /api/v1/runs/{id}/mcap` (the run file's download);
  cached    the cached file served again: within 1.3x of the run file's download, paired.
  ahead     the first viewer of a new upload: the CSV uploaded (`POST /api/v1/runs`, a
            variant of the file each time so each is a new run; a 10-min CSV is 72 MB, past
            `background_ingest_bytes`, so the answer is a 202 job, polled until done), then
            `GET /rrd` at once, timed from the run's arrival (the 201, or the job's end): the
            service exports the `.rrd` after the validation (`Settings.rrd_ahead`), so this GET
            waits for at most the rest of that export. Paired with the new run's download;
            also the seconds from the run's arrival until its `.rrd` is in the cache.

Each pair is repeated (>= 5, alternating order); median and min-max of the ratio printed,
with the server's CPU seconds (user + system of the `mrlab serve` process) per request:
the figure the machine's load does not move, where wall time is a share of 2 cores.
The data folder and the server are removed/stopped at the end.

    .venv/bin/python benchmarks/bench_rrd_service.py [--minutes 10] [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

import harness as h
import httpx
import psutil

HERE = Path(__file__).resolve().parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def timed_get(c: httpx.Client, url: str) -> tuple[float, int]:
    """Seconds to the last byte of a GET, and the bytes read; raises on a non-200."""
    t0 = time.perf_counter()
    n = 0
    with c.stream("GET", url) as r:
        if r.status_code != 200:
            raise SystemExit(f"GET {url}: {r.status_code} {r.read()[:300]!r}")
        for chunk in r.iter_bytes():
            n += len(chunk)
    return time.perf_counter() - t0, n


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    print(f"bench_rrd_service: {h.load()}")
    with h.tempdir() as work:
        data = work / "data"
        csv = work / "run.csv"
        h.run_process(h.python(str(HERE / "bench_ingest.py"), "--stage", "make", str(csv), str(int(a.minutes * 60_000))))
        env = {"MRLAB_DATA_DIR": str(data)}  # the defaults a user has: automatic validation on
        rid = json.loads(h.run_process([h.tool("mrlab"), "ingest", str(csv), "--rig", "bench", "--kind", "staircase",
                                        "--json"], env=env).stdout)["run_id"]
        port = free_port()
        server = subprocess.Popen(h.python("-m", "mrlab.cli.main", "serve"), env={**os.environ, **env, "MRLAB_PORT": str(port)},
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        base = f"http://127.0.0.1:{port}/api/v1/runs/{rid}"
        try:
            h.wait_healthy(f"http://127.0.0.1:{port}", 240)
            token = (data / "admin-token").read_text().strip()
            cache = data / "cache" / "rrd"
            proc = psutil.Process(server.pid)
            cpu_s: dict[str, list[float]] = {"rrd": [], "cached": [], "mcap": []}

            def server_cpu() -> float:
                t = proc.cpu_times()
                return t.user + t.system + t.children_user + t.children_system

            def timed(kind: str, url: str) -> tuple[float, int]:
                c0 = server_cpu()
                out = timed_get(c, url)
                cpu_s[kind].append(server_cpu() - c0)
                return out

            with httpx.Client(headers={"Authorization": f"Bearer {token}"}, timeout=300) as c:
                timed_get(c, f"{base}/mcap")  # warm: the page cache and the route's imports
                timed_get(c, f"{base}/rrd")
                sizes: dict[str, int] = {}

                def uncached(i: int) -> float:
                    shutil.rmtree(cache, ignore_errors=True)
                    s, sizes["rrd"] = timed("rrd", f"{base}/rrd")
                    return s

                def cached(i: int) -> float:
                    return timed("cached", f"{base}/rrd")[0]

                def download(i: int) -> float:
                    s, sizes["mcap"] = timed("mcap", f"{base}/mcap")
                    return s

                pu = h.paired(uncached, download, a.repeats)
                pc = h.paired(cached, download, a.repeats)
                ahead = [first_viewer(c, f"http://127.0.0.1:{port}", csv, i, cache, work) for i in range(a.repeats)]
        finally:
            server.terminate()
            try:
                server.wait(20)
            except subprocess.TimeoutExpired:
                server.kill()
    wall = statistics.median(pu.target_s)
    med = statistics.median
    h.emit(f"`GET /rrd` {a.minutes:g}-min 1 kHz run, export on a miss (`mrlab serve`)", "< 3 s",
           f"{wall:.2f} s median ({min(pu.target_s):.2f}-{max(pu.target_s):.2f}), server CPU {med(cpu_s['rrd']):.2f} s "
           f"({min(cpu_s['rrd']):.2f}-{max(cpu_s['rrd']):.2f}), {sizes.get('rrd', 0) / 1e6:.1f} MB; "
           f"{pu.span()} the run file's download over {a.repeats} pairs", h.verdict(wall, "<", 3.0), ratios=pu.ratios)
    mb_rrd, mb_mcap = sizes.get("rrd", 0) / 1e6, sizes.get("mcap", 0) / 1e6
    per_mb = [(t / mb_rrd) / (b / mb_mcap) for t, b in zip(pc.target_s, pc.baseline_s)] if mb_rrd and mb_mcap else []
    h.ratio_row(f"`GET /rrd` cached ({mb_rrd:.1f} MB) / `GET /mcap` download ({mb_mcap:.1f} MB)", pc, "<=", 1.3,
                measured=f"{med(pc.target_s):.2f} s vs {med(pc.baseline_s):.2f} s, server CPU {med(cpu_s['cached']):.2f} s "
                         f"vs {med(cpu_s['mcap']):.2f} s; per MB {med(per_mb) if per_mb else float('nan'):.2f}x")
    pa = h.Paired([x[0] for x in ahead], [x[1] for x in ahead])
    ready = [x[2] for x in ahead]
    arrive = [x[3] for x in ahead]
    h.emit(f"`GET /rrd` of a new {a.minutes:g}-min upload, the first viewer (export ahead after validation)", "< 3 s",
           f"{med(pa.target_s):.2f} s median ({min(pa.target_s):.2f}-{max(pa.target_s):.2f}) from the run's arrival "
           f"(upload answered / job done: {med(arrive):.1f} s after the upload began); `.rrd` in the cache "
           f"{med(ready):.2f} s ({min(ready):.2f}-{max(ready):.2f}) after the arrival; {pa.span()} the new run's "
           f"download over {a.repeats} uploads", h.verdict(med(pa.target_s), "<", 3.0), ratios=pa.ratios)
    return 0


def variant(csv: Path, i: int, out: Path) -> Path:
    """The CSV with the last digit of its first data row set to `i`: a new file (a new
    sha-256, so a new run) with the same shape."""
    raw = bytearray(csv.read_bytes())
    first = raw.index(b"\n") + 1
    end = raw.index(b"\n", first)
    end -= raw[end - 1: end] == b"\r"
    raw[end - 1] = ord("0") + (raw[end - 1] - ord("0") + 1 + i) % 10
    out.write_bytes(bytes(raw))
    return out


def first_viewer(c: httpx.Client, root: str, csv: Path, i: int, cache: Path, work: Path) -> tuple[float, float, float, float]:
    """Upload a variant of the CSV, wait until its run exists, GET its `.rrd` at once:
    (seconds of that GET from the run's arrival, seconds of the new run's download,
    seconds from arrival until the `.rrd` was in the cache, seconds from the upload's
    start to the run's arrival)."""
    path = variant(csv, i, work / f"upload-{i}.csv")
    t_up = time.perf_counter()
    with open(path, "rb") as fh:
        r = c.post(f"{root}/api/v1/runs", files={"file": ("run.csv", fh, "text/csv")},
                   data={"rig": "bench", "kind": "staircase"})
    if r.status_code == 202:
        job = r.json()["id"]
        while True:
            j = c.get(f"{root}/api/v1/jobs/{job}").json()
            if j["status"] in ("done", "failed"):
                break
            time.sleep(0.05)
        if j["status"] != "done":
            raise SystemExit(f"ingest job {job} failed: {j}")
        rid = j["run_id"]
    elif r.status_code == 201:
        rid = r.json()["run"]["id"]
    else:
        raise SystemExit(f"upload: {r.status_code} {r.text[:300]}")
    t_arrive = time.perf_counter()
    path.unlink()
    seen: list[float] = []
    stop = threading.Event()

    def watch() -> None:  # when the exported file appears (atomically, by rename) in the cache
        while not stop.is_set():
            if any(cache.glob(f"{rid}.*.rrd")):
                seen.append(time.perf_counter())
                return
            time.sleep(0.01)

    w = threading.Thread(target=watch, daemon=True)
    w.start()
    timed_get(c, f"{root}/api/v1/runs/{rid}/rrd")
    got = time.perf_counter() - t_arrive  # from the arrival: the GET began right after it
    stop.set()
    w.join()
    ready = (seen[0] if seen else time.perf_counter()) - t_arrive
    down, _ = timed_get(c, f"{root}/api/v1/runs/{rid}/mcap")
    return got, down, ready, t_arrive - t_up


if __name__ == "__main__":
    sys.exit(main())
