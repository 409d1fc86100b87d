"""`mrlab accuracy [--out docs/accuracy.md] [--quick]`: measure every estimator's
accuracy on generated logs of known truth and write the report; exit 5 when a case
missed its bound."""

from __future__ import annotations

from argparse import Namespace
from pathlib import Path

import click

from mrlab.cli import exits
from mrlab.cli.common import emit, json_option


@click.command("accuracy")
@click.option("--out", type=click.Path(path_type=Path, dir_okay=False), default=Path("docs/accuracy.md"),
              show_default=True, help="Markdown file to write.")
@click.option("--quick", is_flag=True, help="Only the bounded grid the default tests run.")
@click.option("--kinds", default="", help="Comma-separated kinds (as uploaded) to run; default all.")
@click.option("--spec", default=None, help="Spec version (default: latest).")
@json_option
def accuracy(out: Path, quick: bool, kinds: str, spec: str | None, as_json: bool) -> int:
    """Measure the estimators' accuracy on generated logs of known truth; write the report."""
    from mrlab.accuracy._cli import run  # deferred: start-up of mrlab accuracy (issue 19)

    rc = run(Namespace(out=out, quick=quick, kinds=kinds, spec=spec))
    if as_json:
        emit({"out": str(out), "missed": bool(rc)}, True)
    return exits.SPEC_FAILED if rc else exits.OK
