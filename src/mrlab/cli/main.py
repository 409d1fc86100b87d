"""Entry point of the `mrlab` command (click). Commands load lazily from `COMMANDS`, so
`mrlab --help` imports none of the science stack. Errors print one line on stderr and exit
with the status of their kind (`mrlab.cli.exits`); a closed pipe exits quietly."""

from __future__ import annotations

import importlib
import os
import sys
from typing import Any

import click

from mrlab import __version__
from mrlab.cli import exits

# name -> (module, attribute, one-line help shown by `mrlab --help` without importing it)
COMMANDS: dict[str, tuple[str, str, str]] = {
    "serve": ("mrlab.cli.serve", "serve", "Start the REST service."),
    "openapi": ("mrlab.cli.serve", "openapi", "Write the OpenAPI document."),
    "ingest": ("mrlab.cli.runs", "ingest", "Ingest a log file, or a DICOM file, zip or folder, into a run."),
    "runs": ("mrlab.cli.runs", "runs", "List, show, edit, audit, export and delete runs."),
    "token": ("mrlab.cli.tokens", "token", "Manage bearer tokens."),
    "validate": ("mrlab.cli.validate", "validate", "Validate a run against a spec version."),
    "simulate": ("mrlab.cli.simulate", "simulate", "Run a protocol on the simulated robot and store the run."),
    "fit": ("mrlab.cli.twin", "fit", "Fit the simulator's physical parameters to a run (the rig's digital twin)."),
    "reproduce": ("mrlab.cli.twin", "reproduce", "Reproduce the paper's figures on Monte Carlo draws (HTML, JSON)."),
    "workspace": ("mrlab.cli.workspace", "workspace", "Needle-tip workspace map (K1) and liver coverage (K2)."),
    "nightly": ("mrlab.cli.nightly", "nightly", "Validate new runs and write the nightly report."),
    "replay": ("mrlab.cli.replay", "replay", "Open a run in the Rerun viewer, or write its .rrd."),
    "session": ("mrlab.cli.session", "session", "Live sessions on a rig or the simulator."),
    "accuracy": ("mrlab.cli.accuracy", "accuracy", "Measure the estimators' accuracy on generated logs."),
    "fsck": ("mrlab.cli.fsck", "fsck", "Check the catalog against the data folder (and repair on request)."),
    "completion": ("mrlab.cli.completion", "completion", "Print the shell completion script (bash, zsh, fish)."),
}

COMPLETE_VAR = "_MRLAB_COMPLETE"
EPILOG = ("Exit status: " + "; ".join(f"{code} {what}" for code, what in exits.MEANINGS.items()
                                       if code in (0, 1, 2, 3, 4, 5, 6, 7)) + ".")


class LazyGroup(click.Group):
    """A group whose subcommands are imported only when one is run or asked about."""

    def __init__(self, *args: Any, lazy: dict[str, tuple[str, str, str]], **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.lazy = lazy

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted({*super().list_commands(ctx), *self.lazy})

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name in self.lazy:
            module, attr, _ = self.lazy[name]
            return getattr(importlib.import_module(module), attr)
        return super().get_command(ctx, name)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(n, self.lazy[n][2] if n in self.lazy else (self.commands[n].get_short_help_str()))
                for n in self.list_commands(ctx)]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=LazyGroup, lazy=COMMANDS, epilog=EPILOG, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "-V", "--version", prog_name="mrlab", message="%(prog)s %(version)s")
@click.option("--progress", type=click.Choice(["auto", "always", "never"]), default=None,
              help="Progress bars on stderr: auto (when it is a terminal, default), always, never "
                   "(also MRLAB_PROGRESS).")
def cli(progress: str | None) -> None:
    """mrlab: the lab data system of the MR-safe hydrostatic master-slave needle robot.

    Settings come from MRLAB_* variables (MRLAB_DATA_DIR, MRLAB_CATALOG_URL, ...). Every
    command takes --json; results go to stdout, messages and progress to stderr."""


def _quiet_stdout() -> None:
    """Point stdout at /dev/null, so the interpreter's last flush does not fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # a test's captured stdout has no descriptor
        pass


def main(argv: list[str] | None = None) -> int:
    """Run `mrlab argv`; the exit status (`mrlab.cli.exits`)."""
    if COMPLETE_VAR in os.environ:  # the shell asks for completions: click answers and exits
        cli.main(args=argv, prog_name="mrlab", complete_var=COMPLETE_VAR)
    args = sys.argv[1:] if argv is None else list(argv)
    try:
        try:
            with cli.make_context("mrlab", args) as ctx:
                rv = cli.invoke(ctx)
        finally:
            sys.stdout.flush()
    except BrokenPipeError:
        _quiet_stdout()
        return exits.BROKEN_PIPE
    except click.exceptions.Exit as e:  # --help, --version
        return int(e.exit_code)
    except click.ClickException as e:  # usage errors, bad parameters
        e.show()
        return exits.USAGE if isinstance(e, click.UsageError) else exits.BAD_INPUT
    except (click.Abort, KeyboardInterrupt, EOFError):
        click.echo("", err=True)
        return exits.INTERRUPTED
    except Exception as err:
        code = exits.of_exception(err)
        if code == exits.ERROR and not isinstance(err, OSError) and _traceback_wanted():
            raise
        click.echo(f"mrlab: {err}", err=True)
        return code
    return int(rv or 0)


def _traceback_wanted() -> bool:
    """MRLAB_TRACEBACK=1: unexpected errors show their traceback (for bug reports)."""
    return os.environ.get("MRLAB_TRACEBACK", "") not in ("", "0")


if __name__ == "__main__":
    sys.exit(main())
