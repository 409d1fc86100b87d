"""What every `mrlab` command shares: `--json`, printing, progress bars, and the run
metadata options derived from `mrlab.runmeta` (one definition, never retyped)."""

from __future__ import annotations

import gc
import json
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from typing import Any

import click

from mrlab import progress

json_option = click.option("--json", "as_json", is_flag=True,
                           help="Print the result as JSON (the REST reply where there is one) instead of text.")


def emit(obj: Any, as_json: bool, text: Callable[[], Iterable[str]] | None = None) -> None:
    """`obj` as indented JSON with `--json`, else the lines of `text()` (default: JSON too)."""
    if as_json or text is None:
        click.echo(json.dumps(obj, indent=2, default=str))
    else:
        for line in text():
            click.echo(line)


# gc thresholds of a one-shot command: the start-up imports and the parse allocate many
# long-lived objects, and the default gen-0 threshold (700) makes the collector rescan them
# over and over (~0.2 s of a 3 s `mrlab ingest`); a process that exits soon collects rarely
ONE_SHOT_GC_THRESHOLDS = (100_000, 50, 1_000)


def one_shot_gc(*, starting: bool = False) -> None:
    """Collect rarely in a command that exits when done (not in `serve`/`session`).
    `starting`: no collection at all until `one_shot_started()` (the imports and the
    service's set-up make objects that live to the exit: 23 collections, ~0.06 s of a
    10-min `mrlab ingest`, found nothing to free)."""
    gc.set_threshold(*ONE_SHOT_GC_THRESHOLDS)
    if starting:
        gc.disable()


def one_shot_started(*, freeze: bool = True) -> None:
    """Collection on again; `freeze`: the start-up's objects first kept out of every later
    collection."""
    if freeze and not gc.isenabled():
        gc.freeze()
    gc.enable()


def blas_one_thread() -> None:
    """A one-shot command's BLAS on one thread unless OPENBLAS_NUM_THREADS says otherwise:
    numpy's OpenBLAS starts a worker per further core at import, and each spins ~0.1 CPU s
    waiting for work the command's small fits never give it (on 2 cores, taken from the
    parse of a `mrlab ingest`). Only before numpy is loaded (it reads the variable then)."""
    if "numpy" not in sys.modules:
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def note(message: str) -> None:
    """A line for the person at the terminal (stderr), never mixed into the output."""
    click.echo(message, err=True)


# -- progress ----------------------------------------------------------------------------

def progress_choice() -> str:
    """auto, always or never: `mrlab --progress`, else MRLAB_PROGRESS, else auto."""
    ctx = click.get_current_context(silent=True)
    return (ctx.find_root().params.get("progress") if ctx else None) or os.environ.get("MRLAB_PROGRESS", "auto")


def progress_wanted() -> bool:
    """Bars on stderr when it is a terminal; `--progress always|never` overrides."""
    choice = progress_choice()
    return choice == "always" or (choice == "auto" and sys.stderr.isatty())


class Bars:
    """A `mrlab.progress` listener drawing one bar per task on stderr (percentage, rate,
    time left), redrawn at most `hz` times a second; a task of unknown total shows a count."""

    def __init__(self, label: str, hz: float = 10.0, width: int = 30, file=None) -> None:
        self.label, self.period_s, self.width = label, 1.0 / hz, width
        self.file = file or sys.stderr
        self._task: str | None = None
        self._t0 = self._last = 0.0
        self._drawn = False

    def __call__(self, p: progress.Progress) -> None:
        now = time.monotonic()
        if p.task != self._task:
            self.close()
            self._task, self._t0 = p.task, now
        elif p.fraction != 1.0 and now - self._last < self.period_s:
            return
        self._last = now
        self.file.write("\r" + self.line(p, now - self._t0))
        self.file.flush()
        self._drawn = True

    def line(self, p: progress.Progress, elapsed_s: float) -> str:
        """`label task [#####-----]  45%  eta 3s` (or `label task: 1,234 unit`)."""
        head = f"{self.label} {p.task}"
        f = p.fraction
        if f is None:
            return f"{head}: {p.done:,.0f} {p.unit}".rstrip()
        fill = int(round(f * self.width))
        left = elapsed_s * (1 - f) / f if f > 0 else None
        eta = "" if f >= 1 or left is None else f"  eta {_duration(left)}"
        return f"{head} [{'#' * fill}{'-' * (self.width - fill)}] {100 * f:3.0f}%{eta}    "

    def close(self) -> None:
        if self._drawn:
            self.file.write("\n")
            self.file.flush()
        self._task, self._drawn = None, False


def _duration(s: float) -> str:
    return f"{s:.0f}s" if s < 90 else f"{s / 60:.0f}min"


@contextmanager
def bars(label: str) -> Iterator[None]:
    """Within the block, `mrlab.progress` reports show as bars on stderr (if wanted)."""
    if not progress_wanted():
        yield
        return
    b = Bars(label)
    with progress.listening(b):
        try:
            yield
        finally:
            b.close()


# -- run metadata options ----------------------------------------------------------------

def meta_options(fields: Iterable, *, required: bool = True) -> Callable:
    """A decorator adding one `--flag` per run metadata field that has CLI names
    (`MetaField.cli`), kept as text: `runmeta.parse_meta` parses and checks the values."""
    fields = [f for f in fields if f.cli]

    def deco(fn: Callable) -> Callable:
        for f in reversed(fields):
            fn = click.option(*(f"--{c}" for c in f.cli), f.key, default=None,
                              metavar=f.unit.upper() if f.unit else "TEXT", required=required and f.required,
                              help=f.help())(fn)
        return fn

    return deco


def meta_values(params: dict[str, Any], fields: Iterable) -> dict[str, str]:
    """The metadata options that were given, by field key."""
    return {f.key: params[f.key] for f in fields if f.cli and params.get(f.key) is not None}
