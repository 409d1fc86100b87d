"""Quick reads for the CLI on a SQLite catalog, without SQLAlchemy, pydantic or the
analysis stack (`store.catalog.lite`): a page of runs, one run and a cached verdict, in the same
JSON as the full path. Each returns None when it cannot answer as the full path would
(another database, a catalog to migrate, no cached verdict): the caller then takes it."""

from __future__ import annotations

import json
from typing import Any

from mrlab import settings_env
from mrlab.store.catalog.lite import baseline_id, meta_digest, open_lite
from mrlab.store.catalog.records import run_json, validation_dict
from mrlab.validate.spec_files import file_digest, spec_versions, specs_dir


def runs_page(*, limit: int, offset: int, sort: str, **filters: str | None) -> tuple[list[dict[str, Any]], int] | None:
    """(items, total) of `mrlab runs ls` / GET /runs, or None (take the full path)."""
    with open_lite(settings_env.catalog_url(), settings_env.data_dir()) as cat:
        if cat is None:
            return None
        page = cat.list_runs(limit=limit, offset=offset, sort=sort, **filters)
        if page is None:
            return None
        rows, total = page
        return [run_json(r) for r in rows], total


def run_record(run_id: str) -> dict[str, Any] | None:
    """One run's record (`mrlab runs show` / GET /runs/{id}), or None (take the full path,
    which also says NotFound)."""
    with open_lite(settings_env.catalog_url(), settings_env.data_dir()) as cat:
        run = cat.run(run_id) if cat is not None else None
        return None if run is None else run_json(run)


def cached_validation(run_id: str, spec_version: str | None = None) -> dict[str, Any] | None:
    """The cached verdict `Validator.validate(run_id, spec_version=...)` would return
    (same spec text, metadata, kind and baseline), or None (take the full path)."""
    versions = spec_versions()
    version = spec_version or (versions[-1] if versions else None)
    if version is None or version not in versions:
        return None  # the full path names the versions there are
    digest = file_digest(specs_dir() / f"{version}.toml")
    with open_lite(settings_env.catalog_url(), settings_env.data_dir()) as cat:
        if cat is None:
            return None
        run = cat.run(run_id)
        if run is None:
            return None  # the full path says NotFound
        meta = json.loads(run.metadata_json or "{}")
        kind = run.kind if not run.kind_detected else None
        base = baseline_id(cat.scalar, run, {t.tag for t in run.tags}, meta)
        hit = cat.cached_validation(run_id, version, digest, meta_digest(meta, kind, base))
        return None if hit is None else validation_dict(hit) | {"cached": True}
