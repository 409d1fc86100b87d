"""Simulated runs in the catalog: run a protocol on the simulator, write the MCAP
atomically, catalogue it (source 'simulation', metadata simulated=true) and validate."""

from __future__ import annotations

import time
import uuid

from mrlab.store.catalog import Catalog
from mrlab.store.catalog.runs import catalog_run
from mrlab.store.files import LocalStore
from mrlab.store.runfile import shift_time, write_run


def new_run_id() -> str:
    return f"run_{uuid.uuid4().hex[:20]}"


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
    on_commit=None,
) -> str:
    """Simulate `protocol` and store it as a run; returns the run id. The line length
    defaults to the protocol's bench line, the one its published figures were measured on.
    `on_commit(session, run_id)` adds to the run's commit (its post-ingest jobs)."""
    from mrlab.protocols import get_protocol
    from mrlab.sim import simulate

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
    return publish_simulated(store, catalog, run, on_commit=on_commit)


def publish_simulated(store, catalog, run, *, on_commit=None) -> str:
    """Write a simulated run's MCAP and its catalog row (source "simulation"); `on_commit(s,
    run_id)` runs in the row's transaction. The file is removed if the row is not written."""
    run_id = new_run_id()
    final = store.run_path(run_id)
    with store.writing(final) as fh:
        write_run(run, fh)
    try:
        with catalog.session() as s:
            catalog_run(s, run_id, final, meta=run.metadata, source="simulation", data_dir=store.data_dir)
            if on_commit is not None:
                s.flush()
                on_commit(s, run_id)
    except BaseException:
        final.unlink(missing_ok=True)
        raise
    return run_id
