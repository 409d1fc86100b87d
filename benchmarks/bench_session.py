"""Live-session loop timing: start lateness (p50, p99, max) and overruns of the 1 kHz
control loop on the simulator with MCAP recording and live Rerun streaming on, against a
bare deadline loop (no work, no recording) of the same length and policy, measured in the
same run as the baseline. "fifo" is the default session (realtime_priority None: SCHED_FIFO
when the process may), "normal" asks for realtime_priority=0.

    .venv/bin/python benchmarks/bench_session.py              # 60 s per configuration
    .venv/bin/python benchmarks/bench_session.py --seconds 10 # quick
    --policy normal|fifo|both (default both): CFS, or SCHED_FIFO for the loop thread only.
    --cli 5                                                   # the README's path, 5 pairs
    --cli 3 --ablate                                          # the same per MRLAB_SESSION_RT (none, each, all)

`--cli N`: the README's path as a user runs it, `mrlab session run --adapter sim --duration S
--json` (the default: SCHED_FIFO priority 40 when the process may; the output says which it
got) as a whole process, paired N times (alternating) with a bare loop of the same length
and policy in its own process; median and min-max of the p99 ratio.

Target (issue 6): each cycle starts at most 0.2 ms late at p99, no overrun, on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

import harness as h

SERVER = """
import sys, time
import rerun as rr
rec = rr.RecordingStream("mrlab_bench_viewer")
print(rr.serve_grpc(grpc_port=int(sys.argv[1]), recording=rec, server_memory_limit="512MiB"), flush=True)
time.sleep(float(sys.argv[2]))
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def bare_loop(seconds: float, rate_hz: float, fifo: bool) -> dict:
    """The scheduling alone: a Ticker with no work, in its own thread, same policy."""
    from mrlab.session.ticker import Ticker

    out: dict = {}

    def run() -> None:
        if fifo:
            from mrlab.session.messages import DEFAULT_REALTIME_PRIORITY

            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(DEFAULT_REALTIME_PRIORITY))
        tick = Ticker(rate_hz, history=int(seconds * rate_hz) + 16)
        tick.start()
        n = int(seconds * rate_hz)
        for _ in range(n):
            tick.wait()
            tick.done()
        out.update(tick.stats().as_dict())

    th = threading.Thread(target=run)
    th.start()
    th.join()
    return out


def session_run(seconds: float, rate_hz: float, fifo: bool, stream_url: str | None, data: Path) -> dict:
    from mrlab.session.manager import SessionManager
    from mrlab.session.messages import Collaborative, ModeSpec, SessionRequest

    m = SessionManager(data)
    # collaborative with the C2 fixture armed and a protocol running: the heaviest mode law
    req = SessionRequest(adapter="sim", protocol="trapezoid", duration_s=seconds, rate_hz=rate_hz,
                         mode=ModeSpec(mode="collaborative", collaborative=Collaborative(virtual_fixture=True)),
                         rerun_url=stream_url, realtime_priority=None if fifo else 0)  # fmt: skip
    info = m.start(req)
    session = m._get(info.id)
    info = m.wait(info.id, seconds * 3 + 30)
    rec = session.recorder
    size = Path(info.mcap_path).stat().st_size
    fifo_ok = any(e.kind == "realtime" and e.severity == "info" for e in session.events)
    return {**info.loop.model_dump(), "status": info.status, "mcap_bytes": size, "lost": rec.lost,
            "max_flush_gap_s": rec.max_flush_gap_s, "flushes": rec.flushes, "stream_errors": rec.sink_errors,
            "streamed": stream_url is not None and not rec.sink_errors, "fifo": fifo_ok}  # fmt: skip


def cli_pairs(seconds: float, pairs: int, rt: str | None = None) -> int:
    """The README's `mrlab session run` (whole process, default scheduling) against a bare
    loop process of the same length and policy (FIFO when the session got it), paired.
    `rt`: MRLAB_SESSION_RT for the session (None: the default, all of them)."""
    sess, bare, sched = [], [], []
    extra = {} if rt is None else {"MRLAB_SESSION_RT": rt}
    c0 = resource.getrusage(resource.RUSAGE_CHILDREN)

    def session(i: int) -> float:
        with tempfile.TemporaryDirectory(prefix="mrlab-bench-session-") as d:
            out = h.run_process([h.tool("mrlab"), "session", "run", "--adapter", "sim", "--duration", f"{seconds:g}", "--json"],
                                env={"MRLAB_DATA_DIR": d, "MRLAB_AUTO_VALIDATE": "false", **extra}, ok_codes=(0, 5))
        d_ = json.loads(out.stdout)
        sess.append(d_["session"]["loop"])
        sched.append(d_.get("scheduling") or "?")
        return max(d_["session"]["loop"]["late_p99_s"], 1e-9)

    def baseline(i: int) -> float:
        fifo = not sched or "SCHED_FIFO priority" in sched[-1]
        out = h.run_process(h.python(__file__, "--bare", f"{seconds:g}", *(["--policy", "fifo"] if fifo else ["--policy", "normal"])))
        b = json.loads(out.stdout.strip().splitlines()[-1])
        bare.append(b)
        return max(b["late_p99_s"], 1e-9)

    p = h.paired(session, baseline, pairs)
    p99 = statistics.median(x["late_p99_s"] for x in sess)
    over = [x["overruns"] for x in sess]
    ok = p99 < 200e-6 and max(over) == 0
    c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (c1.ru_utime + c1.ru_stime - c0.ru_utime - c0.ru_stime) / pairs  # a session and a bare loop process
    h.emit(f"`mrlab session run --duration {seconds:g}` (README path, {'default scheduling' if rt is None else 'MRLAB_SESSION_RT=' + rt}) "
           f"start lateness p99, "
           f"{pairs} pairs with a bare loop process of the same length", "< 0.2 ms, 0 overruns",
           f"p99 {p99 * 1e3:.3f} ms median ({min(x['late_p99_s'] for x in sess) * 1e3:.3f}-"
           f"{max(x['late_p99_s'] for x in sess) * 1e3:.3f}), overruns {min(over)}-{max(over)}, max "
           f"{max(x['late_max_s'] for x in sess) * 1e3:.1f} ms; bare loop p99 "
           f"{statistics.median(b['late_p99_s'] for b in bare) * 1e3:.3f} ms, overruns "
           f"{min(b['overruns'] for b in bare)}-{max(b['overruns'] for b in bare)}; p99 ratio {p.span()}; "
           f"CPU {cpu:.1f} s per pair (both processes); scheduling: {sched[0]}", "PASS" if ok else "FAIL", ratios=p.ratios)
    return 0


def us(x: float) -> str:
    return f"{x * 1e6:8.1f}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="session length per configuration (default 60)")
    ap.add_argument("--rate-hz", type=float, default=1000.0)
    ap.add_argument("--policy", choices=("normal", "fifo", "both"), default="both")
    ap.add_argument("--no-stream", action="store_true", help="recording only, no Rerun streaming")
    ap.add_argument("--cli", type=int, default=0, metavar="PAIRS", help="the README's `mrlab session run`, paired")
    ap.add_argument("--rt", default=None, help="MRLAB_SESSION_RT for --cli (default: the setting's default)")
    ap.add_argument("--ablate", action="store_true", help="--cli once per MRLAB_SESSION_RT: none, each alone, all")
    ap.add_argument("--bare", type=float, default=None, help=argparse.SUPPRESS)  # one bare loop, JSON (for --cli)
    args = ap.parse_args()
    if args.bare is not None:
        print(json.dumps(bare_loop(args.bare, args.rate_hz, args.policy == "fifo")))
        return 0
    if args.cli and args.ablate:
        for rt in ("none", "affinity", "mlock", "gc", "affinity,mlock,gc"):
            cli_pairs(args.seconds, args.cli, rt)
        return 0
    if args.cli:
        return cli_pairs(args.seconds, args.cli, args.rt)

    policies = {"normal": [False], "fifo": [True], "both": [False, True]}[args.policy]
    server = None
    url = None
    if not args.no_stream:
        port = free_port()
        total = args.seconds * len(policies) * 1.5 + 60
        server = subprocess.Popen([sys.executable, "-c", SERVER, str(port), str(total)], stdout=subprocess.PIPE, text=True)
        url = server.stdout.readline().strip()
    print(f"# bench_session: {args.seconds:g} s per configuration at {args.rate_hz:g} Hz on the simulator, "
          f"MCAP recording on, Rerun streaming {'on (' + url + ', server in its own process)' if url else 'off'}")  # fmt: skip
    print(f"# cpus {os.cpu_count()}, load average at start {os.getloadavg()[0]:.2f}, python {sys.version.split()[0]}")
    print(f"{'configuration':34s} {'p50 us':>8s} {'p99 us':>8s} {'max us':>8s} {'work p99':>8s} {'overrun':>7s} "
          f"{'skipped':>7s} {'cycles':>7s}")  # fmt: skip
    results = []
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for fifo in policies:
                tag = "SCHED_FIFO (the default)" if fifo else "CFS (realtime_priority=0)"
                base_s = args.seconds  # the bare loop runs as long as the session
                b = bare_loop(base_s, args.rate_hz, fifo)
                print(f"{'bare loop, ' + tag + f' ({base_s:g} s)':34s} {us(b['late_p50_s'])} {us(b['late_p99_s'])} "
                      f"{us(b['late_max_s'])} {us(b['work_p99_s'])} {b['overruns']:7d} {b['skipped']:7d} {b['cycles']:7d}")  # fmt: skip
                s = session_run(args.seconds, args.rate_hz, fifo, url, Path(tmp) / tag.split()[0])
                print(f"{'session, ' + tag:34s} {us(s['late_p50_s'])} {us(s['late_p99_s'])} {us(s['late_max_s'])} "
                      f"{us(s['work_p99_s'])} {s['overruns']:7d} {s['skipped']:7d} {s['cycles']:7d}")  # fmt: skip
                ratio = s["late_p99_s"] / b["late_p99_s"] if b["late_p99_s"] > 0 else float("inf")
                ok = s["late_p99_s"] <= 200e-6 and s["overruns"] == 0
                print(f"  p99 ratio session/bare {ratio:.2f}; recorder: {s['flushes']} flushes, max gap "
                      f"{s['max_flush_gap_s']:.3f} s, {s['lost']} samples lost, MCAP {s['mcap_bytes'] / 1e6:.1f} MB; "
                      f"streamed {s['streamed']} {s['stream_errors'] or ''}; fifo granted {s['fifo']}; status {s['status']}")  # fmt: skip
                print(f"  target p99 <= 200 us and 0 overruns: {'MET' if ok else 'NOT MET'}")
                h.emit(f"live session {args.seconds:g} s at {args.rate_hz:g} Hz, {tag}, recording"
                       f"{' + Rerun stream' if url else ''}: start lateness p99",
                       "< 0.2 ms, 0 overruns", f"{s['late_p99_s'] * 1e3:.3f} ms, {s['overruns']} overruns, max "
                       f"{s['late_max_s'] * 1e3:.2f} ms; bare loop ({base_s:g} s) p99 {b['late_p99_s'] * 1e3:.3f} ms, "
                       f"ratio {ratio:.2f}; FIFO granted {s['fifo']}", "PASS" if ok else "FAIL")
                results.append(ok)
    finally:
        if server is not None:
            server.kill()
            server.wait(5)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"# peak RSS {rss:.0f} MiB; load average at end {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
