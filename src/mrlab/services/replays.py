"""A run's `.rrd` in the service's cache: which files it is exported from (the run file,
its validation sidecar, the run's kind, a twin's real run) and where it is kept. One
definition for the `GET /rrd` route and the export ahead (`services/rrd_ahead.py`), so
both produce the same cache file."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from mrlab.errors import InvalidRequest
from mrlab.kinds import KINDS
from mrlab.store.catalog.runs import get_run
from mrlab.store.runfile import verdicts_sidecar

if TYPE_CHECKING:
    from mrlab.services.container import Services


def run_files(services: Services, run_id: str) -> tuple[Path, Path | None, str]:
    """(local MCAP, local verdicts sidecar or None, the run's kind) of a catalogued run."""
    with services.catalog.session() as s:
        run = get_run(s, run_id)
        key, kind = run.mcap_path, run.kind
    sidecar_key = verdicts_sidecar(key)
    sidecar = services.store.local(sidecar_key) if services.store.exists(sidecar_key) else None
    return services.store.local(key), sidecar, kind if kind in KINDS else "free"


def rrd_cache_dir(services: Services) -> Path:
    return services.settings.data_dir / "cache" / "rrd"


def rrd_path(services: Services, run_id: str, kind: str | None = None, compare: str | None = None) -> Path:
    """The cached `.rrd` of a run (or of the run beside `compare`; a twin run, `runs.twin_of`
    set, beside its real run with their difference), exported on a miss."""
    from mrlab.replay.cache import cached_comparison, cached_rrd  # deferred: rerun loads with the first export

    mcap, sidecar, run_kind = run_files(services, run_id)
    kind = kind or run_kind
    with services.catalog.session() as s:
        real_id = get_run(s, run_id).twin_of
    if compare is None and real_id is not None:  # a twin: shown with its real run and their difference
        from mrlab.services.twins import cached_twin_rrd  # deferred: the twin's exporter loads rerun

        real_mcap, _, _ = run_files(services, real_id)
        out = cached_twin_rrd((real_id, real_mcap), (run_id, mcap), kind, rrd_cache_dir(services))
    elif compare is None:
        out = cached_rrd(run_id, mcap, kind, rrd_cache_dir(services), verdicts_path=sidecar)
    elif compare == run_id:
        raise InvalidRequest(f"names the run itself ({run_id!r}); give another run", field="compare")
    else:
        other, other_sidecar, _ = run_files(services, compare)
        out = cached_comparison([(run_id, mcap, sidecar), (compare, other, other_sidecar)], kind, rrd_cache_dir(services))
    services.store.trim_cache(keep=out)  # exports share the one cache bound (Settings.cache_max_bytes)
    return out
