"""Simulated runs in the catalog: run a protocol on the simulator, write the MCAP, and
publish it (`services.publish`: source 'simulation', metadata simulated=true); the result
is a `SimulatedRun` (its id, file and figures, from the writer's summary)."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from sqlalchemy.orm import Session

from mrlab.constants import DEFAULT_RATE_HZ
from mrlab.protocols import get_protocol
from mrlab.services.publish import Published, new_run_id, publish_run
from mrlab.signals import RunSignals
from mrlab.sim import simulate
from mrlab.store.catalog import Catalog
from mrlab.store.catalog.tables import Run
from mrlab.store.files import LocalStore
from mrlab.store.runfile import shift_time, write_run


@dataclass(frozen=True)
class SimulatedRun:
    """A simulated run, committed: its id and file, what it simulated, its extent and
    message count (the MCAP summary's), and the warnings of its post-ingest work (a
    failed automatic validation; filled by `Services.simulate`)."""

    run_id: str
    path: Path
    protocol: str
    tubing_length_m: float
    seed: int
    rate_hz: float
    start_ns: int | None
    end_ns: int | None
    message_count: int
    warnings: tuple[str, ...] = field(default=())

    @property
    def duration_s(self) -> float | None:
        """From its first to its last message (None for a run without messages)."""
        if self.start_ns is None or self.end_ns is None:
            return None
        return (self.end_ns - self.start_ns) / 1e9


def simulate_run(
    catalog: Catalog,
    store: LocalStore,
    protocol: str,
    *,
    tubing_length_m: float | None = None,
    seed: int = 0,
    rate_hz: float = DEFAULT_RATE_HZ,
    rig: str = "sim",
    tags: list[str] | None = None,
    clock_epoch_ns: int | None = None,
    post_ingest: Sequence[str] = (),
) -> SimulatedRun:
    """Simulate `protocol` and store it as a run (what was stored). The line length
    defaults to the protocol's bench line, the one its published figures were measured on.
    `post_ingest`: kinds of job queued in the run's commit."""
    if tubing_length_m is None:
        tubing_length_m = get_protocol(protocol).line_length_m
    run = simulate(protocol, tubing_length_m=tubing_length_m, seed=seed, rate_hz=rate_hz)
    shift_time(run, clock_epoch_ns if clock_epoch_ns is not None else time.time_ns() // 10**6 * 10**6)
    run.metadata.update(rig=rig, simulated="true", tubing_length_m=repr(float(tubing_length_m)))
    tags = list(tags or [])
    if protocol.endswith("_baseline") and "baseline" not in tags:
        tags.append("baseline")  # the unassisted reference later runs of this rig compare with (C1)
    if tags:
        run.metadata["tags"] = ",".join(tags)
    published = publish_simulated(store, catalog, run, post_ingest=post_ingest)
    summary = published.summary
    return SimulatedRun(published.run_id, published.path, protocol, float(tubing_length_m), seed, rate_hz,
                        summary.start_ns, summary.end_ns, summary.message_count)


def publish_simulated(store: LocalStore, catalog: Catalog, run: RunSignals, *, post_ingest: Sequence[str] = (),
                      rows: Callable[[Session, Run], None] | None = None) -> Published:
    """Write a simulated run's MCAP and publish it (source "simulation"); `rows(s, run)`
    adds to the run's transaction. The file is removed if the row is not written."""
    run_id = new_run_id()
    tmp = store.temp_path(".mcap.part")
    try:
        with open(tmp, "wb") as fh:
            writer = write_run(run, fh)
        return publish_run(catalog, store, run_id, tmp, meta=run.metadata, source="simulation", written=writer,
                           post_ingest=post_ingest, rows=rows)
    finally:
        tmp.unlink(missing_ok=True)
