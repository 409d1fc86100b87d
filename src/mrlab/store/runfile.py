"""Load a run MCAP as RunSignals with only the fields the source really had.

Fixed-layout messages carry every field; a CSV with `slave_q1_mm` alone still writes
q2 and z as 0. The ingest records the fields present per topic in the `mrlab.run`
metadata (`fields:<topic>` = comma list); `load_run` drops the others."""

from __future__ import annotations

from pathlib import Path

from mrlab.signals import RunSignals
from mrlab.store.mcap.reader import iter_blocks, read_run

FIELDS_KEY = "fields:"


def prune(run: RunSignals) -> RunSignals:
    """Drop columns that the `fields:<topic>` metadata says were not in the source."""
    for topic, frame in run.topics.items():
        listed = run.metadata.get(FIELDS_KEY + topic)
        if listed is None:
            continue
        keep = set(listed.split(",")) if listed else set()
        for name in list(frame.columns):
            if name not in keep:
                del frame.columns[name]
    run.topics = {t: f for t, f in run.topics.items() if f.columns}
    return run


def load_run(path: Path, *, topics=None, start_ns: int | None = None, end_ns: int | None = None) -> RunSignals:
    """The run's sample topics, events and metadata, pruned to the fields present."""
    return prune(read_run(path, topics=topics, start_ns=start_ns, end_ns=end_ns))


def iter_run_blocks(path: Path, *, block_ns: int = 10_000_000_000):
    """Bounded-memory blocks of the run, each pruned like `load_run`."""
    for block in iter_blocks(path, block_ns=block_ns):
        yield prune(block)
