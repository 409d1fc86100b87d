"""`mrlab simulate --protocol chirp --tubing-ft 40 [--seed N] [--out run.mcap]`: run a
protocol on the simulator and write the run MCAP (same schemas and topics as ingested
bench logs, metadata `simulated=true`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import BinaryIO

from mrlab.signals import RunSignals
from mrlab.units import to_si


def write_run_mcap(run: RunSignals, fileobj: BinaryIO) -> int:
    """Write a run's sample topics, /events and `mrlab.run` metadata; returns messages."""
    from mrlab.schemas import registry
    from mrlab.store.mcap import RunMcapWriter

    writer = RunMcapWriter(fileobj)
    for topic in run.topics:
        writer.register_topic(topic)
    n = writer.write_frames(run.topics)
    if run.events:
        cid = writer.register_topic("/events")
        cls = registry().message_class("mrlab.Event")
        for ev in run.events:
            msg = cls(kind=ev["kind"], severity=ev["severity"], text=ev["text"],
                      duration_s=ev.get("duration_s", 0.0), source=ev.get("source", "simulator"))
            writer.write_message(cid, ev["t_ns"], msg.SerializeToString())
            n += 1
    writer.add_metadata("mrlab.run", dict(run.metadata))
    writer.finish()
    return n


def _run(args: argparse.Namespace) -> int:
    from mrlab.sim import simulate

    if args.tubing_ft is not None and args.tubing_m is not None:
        raise ValueError("give --tubing-ft or --tubing-m, not both")
    length_m = float(to_si(args.tubing_ft, "ft")) if args.tubing_ft is not None else args.tubing_m
    if length_m is None:
        length_m = float(to_si(40.0, "ft"))
    run = simulate(args.protocol, tubing_length_m=length_m, seed=args.seed, rate_hz=args.rate_hz)
    out = Path(args.out) if args.out else Path(f"{args.protocol}.mcap")
    with open(out, "wb") as fh:
        n = write_run_mcap(run, fh)
    t, _ = run.signal("slave_q1")
    print(f"{out}: protocol {args.protocol}, {t[-1]:.1f} s, tubing {length_m:.2f} m, seed {args.seed}, {n} messages",
          file=sys.stdout)
    return 0


def register(subparsers) -> None:
    """Add the `simulate` subcommand."""
    from mrlab.protocols import PROTOCOLS

    p = subparsers.add_parser("simulate", help="run a protocol on the simulated robot and write its MCAP")
    p.add_argument("--protocol", required=True, choices=[q.name for q in PROTOCOLS])
    p.add_argument("--tubing-ft", type=float, default=None, help="line length in ft (G4: 15-45; default 40)")
    p.add_argument("--tubing-m", type=float, default=None, help="line length in m (instead of --tubing-ft)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rate-hz", type=float, default=1000.0)
    p.add_argument("--out", default=None, help="output MCAP (default <protocol>.mcap)")
    p.set_defaults(func=_run)
