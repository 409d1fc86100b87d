"""`mrlab accuracy [--out docs/accuracy.md] [--quick]`: measure every estimator's
accuracy on generated logs of known truth and write the report."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    from mrlab.accuracy._cli import add_arguments, run

    p = sub.add_parser("accuracy", help="measure the estimators' accuracy on generated logs; write docs/accuracy.md")
    add_arguments(p)
    p.set_defaults(func=run)
