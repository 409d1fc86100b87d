"""Read-ahead: an iterator run in a worker thread a few items ahead of its consumer, so
reading (decompression, decoding: much of it outside the GIL) overlaps the work on each
item. Used by the ingest's parse and the replay export's block reads."""

from __future__ import annotations

import contextvars
import queue
import threading
from collections.abc import Iterator
from typing import TypeVar

T = TypeVar("T")


def prefetch(items: Iterator[T], depth: int = 2, *, name: str = "mrlab-parse") -> Iterator[T]:
    """Run `items` in a worker thread, `depth` items ahead (bounded memory); errors
    raised by the producer are re-raised here, in order."""
    q: queue.Queue = queue.Queue(maxsize=depth)
    done = object()
    stop = threading.Event()

    def produce() -> None:
        try:
            for item in items:
                while not stop.is_set():
                    try:
                        q.put((True, item), timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            q.put((True, done))
        except BaseException as exc:  # handed to the consumer
            q.put((False, exc))

    # the caller's context goes along, so the parser's `mrlab.progress` reports reach its listener
    ctx = contextvars.copy_context()
    worker = threading.Thread(target=ctx.run, args=(produce,), name=name, daemon=True)
    worker.start()
    try:
        while True:
            ok, item = q.get()
            if not ok:
                raise item
            if item is done:
                return
            yield item
    finally:
        stop.set()
        worker.join()
