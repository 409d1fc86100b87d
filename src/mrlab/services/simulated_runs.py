"""Simulated runs in the catalog: run a protocol on the simulator, write the MCAP, and
publish it (`services.publish`: source 'simulation', metadata simulated=true)."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

from sqlalchemy.orm import Session

from mrlab.protocols import get_protocol
from mrlab.services.publish import new_run_id, publish_run
from mrlab.signals import RunSignals
from mrlab.sim import simulate
from mrlab.store.catalog import Catalog
from mrlab.store.catalog.tables import Run
from mrlab.store.files import LocalStore
from mrlab.store.runfile import shift_time, write_run


def simulate_run(
    catalog: Catalog,
    store: LocalStore,
    protocol: str,
    *,
    tubing_length_m: float | None = None,
    seed: int = 0,
    rate_hz: float = 1000.0,
    rig: str = "sim",
    tags: list[str] | None = None,
    clock_epoch_ns: int | None = None,
    post_ingest: Sequence[str] = (),
) -> str:
    """Simulate `protocol` and store it as a run; returns the run id. The line length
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
    return publish_simulated(store, catalog, run, post_ingest=post_ingest)


def publish_simulated(store: LocalStore, catalog: Catalog, run: RunSignals, *, post_ingest: Sequence[str] = (),
                      rows: Callable[[Session, Run], None] | None = None) -> str:
    """Write a simulated run's MCAP and publish it (source "simulation"); `rows(s, run)`
    adds to the run's transaction. The file is removed if the row is not written."""
    run_id = new_run_id()
    tmp = store.temp_path(".mcap.part")
    try:
        with open(tmp, "wb") as fh:
            writer = write_run(run, fh)
        publish_run(catalog, store, run_id, tmp, meta=run.metadata, source="simulation", written=writer,
                    post_ingest=post_ingest, rows=rows)
    finally:
        tmp.unlink(missing_ok=True)
    return run_id
