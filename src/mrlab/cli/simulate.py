"""`mrlab simulate --protocol chirp --tubing-ft 40 [--seed N] [--out run.mcap]`: run a
protocol on the simulator and store it as a run in the catalog (same schemas and topics
as ingested bench logs, metadata `simulated=true`), validated like any other run."""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

from mrlab.settings import get_settings
from mrlab.units import to_si


def _run(args: argparse.Namespace) -> int:
    from mrlab.service import Services
    from mrlab.store.catalog.runs import get_run

    if args.tubing_ft is not None and args.tubing_m is not None:
        raise ValueError("give --tubing-ft or --tubing-m, not both")
    length_m = float(to_si(args.tubing_ft, "ft")) if args.tubing_ft is not None else args.tubing_m
    if length_m is None:
        from mrlab.protocols import get_protocol

        length_m = get_protocol(args.protocol).line_length_m  # the bench line of its published figures
    svc = Services(get_settings())
    try:
        run_id = svc.simulate(args.protocol, tubing_length_m=length_m, seed=args.seed, rate_hz=args.rate_hz,
                              rig=args.rig, tags=[t for t in args.tags.split(",") if t])
        with svc.catalog.session() as s:
            run = get_run(s, run_id)
            path = svc.store.local(run.mcap_path)
            out = {"run_id": run_id, "protocol": args.protocol, "tubing_length_m": length_m, "seed": args.seed,
                   "duration_s": (run.end_ns - run.start_ns) / 1e9, "messages": run.message_count,
                   "verdict": run.verdict}
        if args.out:
            shutil.copyfile(path, args.out)
            out["out"] = str(args.out)
    finally:
        svc.shutdown()
    print(json.dumps(out), file=sys.stdout)
    return 0


def register(subparsers) -> None:
    """Add the `simulate` subcommand."""
    from mrlab.protocols import PROTOCOLS

    p = subparsers.add_parser("simulate", help="run a protocol on the simulated robot and store the run")
    p.add_argument("--protocol", required=True, choices=[q.name for q in PROTOCOLS])
    p.add_argument("--tubing-ft", type=float, default=None, help="line length in ft (G4: 15-45; default: the protocol's bench line, 40 ft for angulation, 15 ft for insertion)")
    p.add_argument("--tubing-m", type=float, default=None, help="line length in m (instead of --tubing-ft)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rate-hz", type=float, default=1000.0)
    p.add_argument("--rig", default="sim")
    p.add_argument("--tags", default="")
    p.add_argument("--out", type=Path, default=None, help="also copy the run's MCAP here")
    p.set_defaults(func=_run)
