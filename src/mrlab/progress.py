"""Progress of long operations (ingest, export, simulation, nightly validation), told to
whoever listens: a CLI progress bar, a background job's row. Cores call `report()`; it
costs a context-variable read when nobody listens. Listeners are per context (thread or
task), so two jobs in two threads never see each other's progress."""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Callable, Iterator
from dataclasses import dataclass


@dataclass(frozen=True)
class Progress:
    """`done` of `total` (None: unknown) `unit`s of the step `task`."""

    task: str
    done: float
    total: float | None = None
    unit: str = ""

    @property
    def fraction(self) -> float | None:
        """0..1 when the total is known (and not zero), else None."""
        if not self.total:
            return None
        return min(1.0, max(0.0, self.done / self.total))


Listener = Callable[[Progress], None]
_listener: contextvars.ContextVar[Listener | None] = contextvars.ContextVar("mrlab_progress", default=None)


def report(task: str, done: float, total: float | None = None, unit: str = "") -> None:
    """Tell the listener of this context (if any) that `task` reached `done` of `total`."""
    fn = _listener.get()
    if fn is not None:
        fn(Progress(task, float(done), None if total is None else float(total), unit))


def bound() -> Callable[..., None]:
    """`report` tied to this context's listener, for code that calls back from threads it
    does not start (pyarrow's readers pull files from their own threads)."""
    fn = _listener.get()
    if fn is None:
        return lambda *a, **k: None
    return lambda task, done, total=None, unit="": fn(
        Progress(task, float(done), None if total is None else float(total), unit))


@contextlib.contextmanager
def listening(fn: Listener | None) -> Iterator[None]:
    """Within the block, `report()` calls in this context (and in threads started with
    a copy of it, see `mrlab.readahead.prefetch`) go to `fn`."""
    token = _listener.set(fn)
    try:
        yield
    finally:
        _listener.reset(token)
