"""`mrlab validate RUN [--spec VERSION] [--force]`: verdicts of one run, exit 1 on a fail."""

from __future__ import annotations

import argparse
import json

from mrlab.settings import get_settings


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("validate", help="validate a run against a spec version")
    p.add_argument("run_id")
    p.add_argument("--spec", help="spec version, e.g. v1 (default: latest)")
    p.add_argument("--force", action="store_true", help="recompute even if cached")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from mrlab.service import Services

    svc = Services(get_settings(auto_validate=False))
    try:
        out = svc.validator.validate(args.run_id, spec_version=args.spec, force=args.force)
    finally:
        svc.shutdown()
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        how = "recognised" if out["kind_detected"] else "given"
        print(f"{args.run_id}: {out['status'].upper()} under spec {out['spec_version']} "
              f"(kind {out['kind']}, {how}){' [cached]' if out['cached'] else ''}"
              + (f": {out['status_reason']}" if out.get("status_reason") else ""))
        for v in out["verdicts"]:
            val = "-" if v["value"] is None else f"{v['value']:.4g}"
            thr = "-" if v["threshold"] is None else f"{v['threshold']:.4g}"
            print(f"  {v['status']:14} {v['check_id']:44} {val:>10} vs {thr:>10} {v['unit'] or '':4} "
                  f"[{','.join(v['spec_ids'])}] {v['reason'] or ''}")
    return 1 if out["status"] == "fail" else 0
