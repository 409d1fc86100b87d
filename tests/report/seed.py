"""Seeding helpers of the report tests and benchmark: staircase runs with a known dead
zone, written as run MCAPs and catalogued through the Ingestor."""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from mrlab.ingest.meta import RunMeta
from mrlab.services import Services
from mrlab.signals import RunSignals
from mrlab.store.mcap.writer import RunMcapWriter
from mrlab.units import PSI_PA

DAY_NS = 86_400 * 10**9
T0 = datetime(2026, 12, 1, 9, 0, tzinfo=UTC)
T0_NS = int(T0.timestamp() * 1e9)


def staircase(dead_zone_m: float, *, top_mm: int = 12, hold_s: float = 0.5, rate_hz: float = 100.0,
              t0_ns: int = 0) -> RunSignals:
    """1 mm steps 0..top and back, `hold_s` holds; the slave follows the master through a
    backlash of width `dead_zone_m` (so the A2 check measures exactly that), 1 psi lines."""
    levels = list(range(0, top_mm + 1)) + list(range(top_mm - 1, -1, -1))
    master = np.repeat(np.array(levels, dtype=float) * 1e-3, int(round(hold_s * rate_hz)))
    t = np.arange(master.size) / rate_hz
    slave = np.empty_like(master)
    pos, half = 0.0, dead_zone_m / 2
    for i, m in enumerate(master):
        if m - pos > half:
            pos = m - half
        elif pos - m > half:
            pos = m + half
        slave[i] = pos
    return RunSignals.from_flat(t, {"master_q1": master, "slave_q1": slave, "line1": PSI_PA + 0 * t}, t0_ns=t0_ns)


def add_run(services: Services, tmp: Path, rig: str, dead_zone_m: float, t0_ns: int, **kw) -> str:
    """Write the staircase MCAP and ingest it; returns the run id."""
    run = staircase(dead_zone_m, t0_ns=t0_ns, **kw)
    path = tmp / f"{rig}-{t0_ns}.mcap"
    with open(path, "wb") as fh:
        w = RunMcapWriter(fh)
        w.add_metadata("mrlab.run", {f"fields:{k}": ",".join(f.columns) for k, f in run.topics.items()})
        w.write_frames(run.topics)
        w.finish()
    up = services.ingestor.accept_path(path)
    res = services.ingest_now(up, RunMeta(rig=rig, kind="staircase", clock_epoch_ns=t0_ns))
    path.unlink()
    return res.run_id


# bench-a: a steady 0.8 mm dead zone (+-5 %) for five days, then 1.5 mm on day 6: inside
# the A2 limit (3 mm with tolerance) but 88 % above the trailing median -> one drift.
# bench-b: steady 1.0 mm throughout -> nothing flagged.
A_DEAD_ZONES = [0.80e-3, 0.84e-3, 0.78e-3, 0.82e-3, 0.79e-3, 1.50e-3]
B_DEAD_ZONES = [1.00e-3, 0.98e-3, 1.02e-3, 1.01e-3, 0.99e-3, 1.00e-3]


