"""`mrlab accuracy` / `python -m mrlab.accuracy`: run the grid, write docs/accuracy.md."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mrlab.accuracy.registry import all_cases
from mrlab.accuracy.report import render
from mrlab.accuracy.runner import evaluate
from mrlab.validate import load_spec


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=Path("docs/accuracy.md"), help="markdown file to write")
    p.add_argument("--quick", action="store_true", help="only the bounded grid the default tests run")
    p.add_argument("--kinds", default="", help="comma-separated kinds (as uploaded) to run; default all")
    p.add_argument("--spec", default=None, help="spec version (default: latest)")


def run(args: argparse.Namespace) -> int:
    """Run the cases, print one line per miss, write the report; 1 if any case missed."""
    spec = load_spec(args.spec) if args.spec else load_spec()
    kinds = {k for k in args.kinds.split(",") if k} or None
    cases = all_cases(quick_only=args.quick, kinds=kinds)
    outcomes = []
    for i, c in enumerate(cases, 1):
        o = evaluate(c, spec)
        outcomes.append(o)
        for p in o.problems():
            print(f"[{i}/{len(cases)}] {c.name}: {p}", file=sys.stderr)
    cmd = "mrlab accuracy" + (" --quick" if args.quick else "") + (f" --kinds {args.kinds}" if kinds else "") + f" --out {args.out}"
    text = render(outcomes, command=cmd, spec_version=spec.version, grid="bounded (quick)" if args.quick else "full")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    missed = sum(bool(o.problems()) for o in outcomes)
    print(f"{len(outcomes)} cases, {missed} with misses; wrote {args.out}")
    return 1 if missed else 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m mrlab.accuracy", description=__doc__.splitlines()[0])
    add_arguments(p)
    return run(p.parse_args(argv))
