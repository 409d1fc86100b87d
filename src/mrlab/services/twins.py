"""Twin runs in the catalog: fit a catalogued run (`mrlab.twin`), store its twin run
beside it linked by `runs.twin_of`, and the real/twin/difference Rerun recording."""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sqlalchemy.orm import Session

from mrlab.kinds import check_kind
from mrlab.signals import RunSignals
from mrlab.store.catalog import Catalog
from mrlab.store.catalog.tables import Run
from mrlab.store.files import LocalStore
from mrlab.twin import forward as M
from mrlab.twin.fit import FitResult, fit_run
from mrlab.twin.runs import difference_signals, fit_json, twin_signals


@dataclass(frozen=True)
class TwinFit:
    """What `fit_and_store` did: the real run, its new twin run, the fit's wall time and
    the fit (estimates, offsets, residuals, ...)."""

    run_id: str
    twin_run_id: str
    seconds: float
    fit: FitResult

    def to_dict(self) -> dict[str, Any]:
        """The JSON a fit job stores and `mrlab fit --json` prints (the fit as `fit_json`)."""
        return {"run_id": self.run_id, "twin_run_id": self.twin_run_id, "seconds": self.seconds,
                "fit": fit_json(self.fit)}


def fit_and_store(catalog: Catalog, store: LocalStore, run_id: str, *, workers: int = 1,
                  post_ingest: Sequence[str] = ()) -> TwinFit:
    """Fit the twin of catalogued run `run_id`, store its twin run linked to it.
    NotFound for an unknown run, Unfittable (a ValueError) for one the twin cannot replay."""
    from mrlab.services.simulated_runs import (
        publish_simulated,  # deferred: start-up time (issue 19), loads mcap, pydantic only when used
    )
    from mrlab.store.catalog.runs import get_run  # deferred: start-up time (issue 19), loads mcap only when used
    from mrlab.store.runfile import load_run  # deferred: start-up time (issue 19), loads mcap only when used

    with catalog.session() as s:
        row = get_run(s, run_id)
        path = store.local(row.mcap_path)
        meta = json.loads(row.metadata_json or "{}")
        meta.update({k: v for k, v in (("kind", row.kind), ("rig", row.rig)) if v})
        if row.tubing_length_m is not None:
            meta["tubing_length_m"] = repr(float(row.tubing_length_m))
        if row.twin_of is not None:
            raise M.Unfittable(f"run {run_id} is itself the twin of {row.twin_of}: fit the real run")
    real = load_run(path)
    real.metadata.update(meta)
    t0 = time.perf_counter()
    fit = fit_run(real, workers=workers)
    twin = twin_signals(real, fit)
    twin.metadata["twin_of"] = run_id

    def link(s: Session, twin_run: Run) -> None:
        twin_run.twin_of = run_id

    twin_id = publish_simulated(store, catalog, twin, post_ingest=post_ingest, rows=link).run_id
    return TwinFit(run_id, twin_id, time.perf_counter() - t0, fit)


def cached_twin_rrd(real: tuple[str, Path], twin: tuple[str, Path], kind: str, cache_dir: str | Path) -> Path:
    """The replay of a twin: real run, twin and their difference in one recording (the
    `mrlab fit --rrd` file), cached under both MCAPs' keys like `replay.cache`'s exports."""
    from mrlab.replay.cache import (  # deferred: start-up time (issue 19), loads mcap, pyarrow, rerun, scipy only when used
        cache_key,
        locked,
    )
    from mrlab.store.runfile import load_run  # deferred: start-up time (issue 19), loads mcap only when used

    check_kind(kind)
    (real_id, real_mcap), (twin_id, twin_mcap) = real, twin
    cache_dir = Path(cache_dir)
    cache_dir.mkdir(parents=True, exist_ok=True)
    key = hashlib.sha256(f"{cache_key(real_id, real_mcap, kind)}|{cache_key(twin_id, twin_mcap, kind)}|twin".encode()
                         ).hexdigest()[:16]  # fmt: skip
    out = cache_dir / f"twin.{twin_id}.{kind}.{key}.rrd"
    if out.is_file():
        return out
    with locked(cache_dir / f".twin.{twin_id}.lock"):
        if not out.is_file():
            export_twin_rrd(load_run(real_mcap), load_run(twin_mcap), out, kind)
    return out


def export_twin_rrd(real: RunSignals, twin: RunSignals, out_path: str | Path, kind: str) -> Path:
    """One Rerun recording with the real run, its twin and their difference."""
    from mrlab.replay import (
        export_comparison,  # deferred: start-up time (issue 19), loads mcap, pyarrow, rerun, scipy only when used
    )

    return export_comparison([("real", real), ("twin", twin), ("difference", difference_signals(real, twin))],
                             out_path, kind)
