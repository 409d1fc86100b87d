"""Entry point of the `mrlab` command. Errors print one line and exit non-zero."""

from __future__ import annotations

import argparse
import importlib
import sys

from mrlab.errors import MrlabError

# Each module defines `register(subparsers)`, adding parsers whose `func(args) -> int` runs.
COMMAND_MODULES: list[str] = [
    "mrlab.cli.serve",
    "mrlab.cli.runs",
    "mrlab.cli.tokens",
    "mrlab.cli.validate",
    "mrlab.cli.simulate",
    "mrlab.cli.workspace",
    "mrlab.cli.nightly",
    "mrlab.cli.replay",
    "mrlab.cli.session",
    "mrlab.cli.accuracy",
    "mrlab.cli.fsck",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mrlab", description="mrlab lab data system")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except MrlabError as err:
        print(f"mrlab: {err}", file=sys.stderr)
        return 2
    except (OSError, ValueError) as err:
        print(f"mrlab: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
