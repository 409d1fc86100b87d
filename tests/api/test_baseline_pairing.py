"""C1 (and M2/M3) baselines pair by rig, kind and line length: a 45 ft run never takes a
15 ft baseline when one through its own line exists; a baseline without a recorded
length is the fallback; `baseline_run` still wins."""

from __future__ import annotations

import numpy as np

from mrlab.ingest.meta import RunMeta
from mrlab.store.catalog.tables import Run
from mrlab.units import FT_M


def _ingest(services, tmp_path, name: str, **meta) -> str:
    k = sum(map(ord, name))  # distinct bytes per run (the same bytes are the same run)
    t = np.arange(0, 1, 1e-3)
    path = tmp_path / f"{name}.csv"
    path.write_text("t_s,needle_force_N\n" + "".join(f"{a:.6f},{np.sin(a) + k:.6f}\n" for a in t))
    up = services.ingestor.accept_path(path)
    return services.ingest_now(up, RunMeta(rig="bench-c", kind="penetration", **meta)).run_id


def _pair(services, run_id):
    with services.catalog.session() as s:
        run = s.get(Run, run_id)
        return services.validator._baseline_id(s, run, {})


def test_baseline_by_line_length(services, tmp_path):
    b15 = _ingest(services, tmp_path, "b15", tubing_length_ft=15, tags=["baseline"], clock_epoch_ns=1_000_000_000_000)
    b45 = _ingest(services, tmp_path, "b45", tubing_length_ft=45, tags=["baseline"], clock_epoch_ns=2_000_000_000_000)
    bnone = _ingest(services, tmp_path, "bnone", tags=["baseline"], clock_epoch_ns=3_000_000_000_000)  # newest
    r45 = _ingest(services, tmp_path, "run45", tubing_length_ft=45, clock_epoch_ns=4_000_000_000_000)
    r30 = _ingest(services, tmp_path, "run30", tubing_length_ft=30, clock_epoch_ns=4_100_000_000_000)
    r_unknown = _ingest(services, tmp_path, "runnone", clock_epoch_ns=4_200_000_000_000)
    assert _pair(services, r45) == b45  # not the newer 15 ft or length-less baselines
    assert _pair(services, r30) == bnone  # no 30 ft baseline: the one with no length recorded
    assert _pair(services, r_unknown) == bnone  # length unknown: the newest of the rig and kind
    assert b15 and abs(45 * FT_M - 13.716) < 1e-9


