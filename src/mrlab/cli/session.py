"""`mrlab session run`: a live session from the command line (same service as the API),
printing its progress, loop figures and the finished file."""

from __future__ import annotations

import argparse
import json
import signal
import time
from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser("session", help="Live sessions on a rig or the simulator.")
    sub = p.add_subparsers(dest="session_command", required=True)
    run = sub.add_parser("run", help="Run one session to its end (Ctrl-C stops it cleanly).")
    run.add_argument("--adapter", default="sim", help="sim | serial:PORT[@BAUD] | udp:HOST:PORT")
    run.add_argument("--protocol", default=None, help="Protocol name (mrlab.protocols); omit for a hold session.")
    run.add_argument("--mode", default=None, choices=("manual", "digital", "hybrid", "collaborative"),
                     help="Default: the protocol's own mode.")  # fmt: skip
    run.add_argument("--sources", default=None, help="hybrid: q1=motor,q2=human,z=human")
    run.add_argument("--duration", type=float, default=None, help="Seconds (default: the protocol's duration).")
    run.add_argument("--rate-hz", type=float, default=1000.0)
    run.add_argument("--tubing-ft", type=float, default=None, help="Tubing length in ft (G4: 15-45).")
    run.add_argument("--allow-sim-fallback", action="store_true")
    run.add_argument("--realtime", type=int, default=None, metavar="PRIO", help="SCHED_FIFO priority of the loop.")
    run.add_argument("--rerun", default=None, help="Stream to a Rerun viewer at this gRPC URL.")
    run.add_argument("--data-dir", type=Path, default=None, help="Default: settings data_dir.")
    run.add_argument("--json", action="store_true", help="Print the final session info as JSON.")
    run.set_defaults(func=run_cmd)


def run_cmd(args: argparse.Namespace) -> int:
    from mrlab.session.manager import SessionManager
    from mrlab.session.models import ModeSpec, SessionRequest
    from mrlab.settings import get_settings
    from mrlab.units import FT_M

    runs_dir = (args.data_dir / "runs") if args.data_dir else get_settings().runs_dir
    mode = None
    if args.mode:
        sources = None
        if args.sources:
            sources = dict(kv.split("=", 1) for kv in args.sources.split(","))
        mode = ModeSpec(mode=args.mode, sources=sources)
    fields = dict(adapter=args.adapter, protocol=args.protocol, mode=mode, duration_s=args.duration,
                  rate_hz=args.rate_hz, allow_sim_fallback=args.allow_sim_fallback, rerun_url=args.rerun, realtime_priority=args.realtime)  # fmt: skip
    if args.tubing_ft is not None:
        fields["tubing_length_m"] = args.tubing_ft * FT_M
    if args.protocol is None and args.duration is None:
        raise ValueError("--duration is needed without --protocol")
    finished: list = []
    manager = SessionManager(runs_dir, on_finished=lambda sid, path, meta: finished.append(path))
    for rec in manager.recover_orphans():
        print(f"recovered unfinished session {rec.session_id} -> {rec.mcap_path}")
    info = manager.start(SessionRequest(**fields))
    print(f"session {info.id}: {info.adapter} ({'simulated' if info.simulated else 'hardware'}), "
          f"mode {info.mode.mode}, protocol {info.protocol}, {info.duration_s} s")  # fmt: skip
    if info.fallback_reason:
        print(f"  fallback: {info.fallback_reason}")
    stop = signal.signal(signal.SIGINT, lambda *a: manager.stop(info.id, wait_s=None))
    try:
        while True:
            cur = manager.wait(info.id, 2.0)
            if cur.status in ("stopped", "estopped", "failed") and finished:
                break
            print(f"  t = {cur.elapsed_s:7.2f} s  late p99 {cur.loop.late_p99_s * 1e3:.3f} ms  "
                  f"overruns {cur.loop.overruns}  events {cur.events}")  # fmt: skip
            time.sleep(0.0)
    finally:
        signal.signal(signal.SIGINT, stop)
    cur = manager.get(info.id)
    if args.json:
        print(json.dumps(cur.model_dump(mode="json"), indent=1))
    print(f"{cur.status} ({cur.stop_reason}); loop late p50 {cur.loop.late_p50_s * 1e6:.1f} us, "
          f"p99 {cur.loop.late_p99_s * 1e6:.1f} us, max {cur.loop.late_max_s * 1e6:.1f} us, "
          f"overruns {cur.loop.overruns}; file {cur.mcap_path}")  # fmt: skip
    return 0 if cur.status != "failed" else 1
