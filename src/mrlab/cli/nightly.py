"""`mrlab nightly [--since DATE] [--out DIR] [--format html,json,junit] [--workers N] [--executor E]`:
validate new and stale runs, write the night's report; exit 1 on a regression (or a run
that could not be validated), 0 otherwise."""

from __future__ import annotations

import argparse
from datetime import UTC, datetime

from mrlab.settings import get_settings


def _since(text: str) -> datetime:
    """DATE (YYYY-MM-DD, midnight UTC) or an ISO 8601 time."""
    try:
        t = datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--since must be YYYY-MM-DD or an ISO 8601 time, got {text!r}") from None
    return t if t.tzinfo else t.replace(tzinfo=UTC)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("nightly", help="validate new runs and write the nightly report",
                       description="Validate every run since the last report (and older runs whose spec changed), "
                                   "then write <data_dir>/reports/<date>.{html,json,xml}. Exit 1 on a regression.")
    p.add_argument("--since", type=_since, help="take runs catalogued, started or validated since DATE "
                                                "(default: since the previous report)")
    p.add_argument("--out", help="also copy the report files into this folder")
    p.add_argument("--format", default="html,json,junit", help="comma list of html, json, junit (default: all)")
    p.add_argument("--date", help="report date YYYY-MM-DD (default: today, UTC)")
    p.add_argument("--spec", help="spec version (default: configured, else latest)")
    p.add_argument("--workers", type=int, default=None,
                   help="validation processes (default: one per CPU; 1 = in this process)")
    p.add_argument("--executor", default=None,
                   help="where validations run: local (process pool), inprocess, dask-local (a Dask LocalCluster "
                        "of --workers processes) or dask://host:port (an existing Dask scheduler); "
                        "default MRLAB_NIGHTLY_EXECUTOR, else local")
    p.add_argument("--drift", type=float, default=0.25,
                   help="flag a key metric moved more than this fraction from its trailing median (default 0.25)")
    p.add_argument("--trailing", type=int, default=5, help="runs in the trailing median (default 5)")
    p.add_argument("--lookback-days", type=int, default=30, help="days of history in the trend plots (default 30)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from mrlab.report import DriftRule, NightlyOptions, run_nightly
    from mrlab.service import Services

    opts = NightlyOptions(
        date=args.date, since=args.since, formats=args.format, workers=args.workers, spec_version=args.spec,
        drift=DriftRule(fraction=args.drift, trailing=args.trailing, min_history=min(3, args.trailing)),
        lookback_days=args.lookback_days, out_dir=Path(args.out) if args.out else None, executor=args.executor)
    svc = Services(get_settings(auto_validate=False))
    try:
        result = run_nightly(svc, opts)
    finally:
        svc.shutdown()
    r = result.report
    rc = r.run_counts
    print(f"nightly {r.date}: {len(r.runs)} runs ({r.n_validated} validated now) under spec {r.spec_version}: "
          f"{rc['pass']} pass, {rc['fail']} fail, {rc['inconclusive']} inconclusive, {rc['error']} error; "
          f"{len(r.regressions)} regression(s) in {result.timings_s['total']:.1f} s")
    for g in r.regressions:
        print(f"  {'NEW ' if g.new else 'known'} {g.kind:11} {g.rig:12} {g.run_id} {g.check_id}: {g.reason}")
    for e in r.errors:
        print(f"  ERROR {e.rig:12} {e.run_id}: {e.error}")
    for fmt, path in result.paths.items():
        print(f"  {fmt:5} {path}")
    return result.exit_code
