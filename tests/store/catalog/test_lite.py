"""The light catalog path (`store.catalog.lite`, `services.quick`) answers exactly as the
full SQLAlchemy path does, and declines (None) where it cannot: no catalog file, a catalog
not at the migration heads, another data folder's catalog, a non-SQLite URL, an unknown
sort key, no cached verdict."""

from __future__ import annotations

import sqlite3

import pytest

from mrlab.api.bodies import RunOut
from mrlab.ingest.meta import RunMeta
from mrlab.services import Services
from mrlab.services.quick import cached_validation, run_record, runs_page
from mrlab.settings import get_settings
from mrlab.settings_env import catalog_url
from mrlab.store.catalog.lite import open_lite
from mrlab.store.catalog.runs import RunFilter, edit_run, list_runs
from tests.helpers import bench_csv

METAS = [
    dict(rig="rig-a", kind="staircase", tags="baseline,a", tubing_length_m=4.6),
    dict(rig="rig-a", kind="staircase", tags="a", tubing_length_m=4.65, operator="ana"),
    dict(rig="rig-a", kind="staircase", tags="b", tubing_length_m=9.1),
    dict(rig="rig-b", kind="chirp", tags="baseline"),
    dict(rig="rig-b", tags="c", fluid="water", notes="no kind given"),
]


@pytest.fixture(scope="module")
def catalogued(tmp_path_factory):
    data = tmp_path_factory.mktemp("lite") / "data"
    mp = pytest.MonkeyPatch()
    mp.setenv("MRLAB_DATA_DIR", str(data))
    svc = Services(get_settings(auto_validate=False))
    ids = []
    for i, meta in enumerate(METAS):
        p = data.parent / f"r{i}.csv"
        p.write_bytes(bench_csv(600 + 100 * i))
        ids.append(svc.ingest_now(svc.ingestor.accept_path(p), RunMeta(**meta), None).run_id)
    with svc.catalog.session() as s:
        edit_run(s, ids[2], {"baseline_run": ids[0]}, who="test")
    for rid in ids[:3]:
        svc.validator.validate(rid)
    yield svc, ids
    svc.shutdown()
    mp.undo()


@pytest.mark.parametrize("sort", ["-start", "start", "duration", "-duration", "rig", "-kind", "catalogued", "id", "-id"])
def test_runs_page_is_the_full_paths_page(catalogued, sort):
    svc, _ = catalogued
    for f in [{}, {"tag": "baseline"}, {"kind": "staircase"}, {"rig": "rig-b", "tag": "c"}, {"verdict": "pass"}]:
        for limit, offset in [(50, 0), (2, 1)]:
            with svc.catalog.session() as s:
                rows, total = list_runs(s, RunFilter(**f), limit=limit, offset=offset, sort=sort)
                full = [RunOut.of(r).model_dump(mode="json") for r in rows]
            assert runs_page(limit=limit, offset=offset, sort=sort, **f) == (full, total), (sort, f)


def test_run_record_is_the_full_paths(catalogued):
    svc, ids = catalogued
    with svc.catalog.session() as s:
        from mrlab.store.catalog.runs import get_run

        for rid in ids:
            assert run_record(rid) == RunOut.of(get_run(s, rid)).model_dump(mode="json")
    assert run_record("run_none") is None


def test_cached_verdict_is_the_full_paths_and_misses_decline(catalogued):
    svc, ids = catalogued
    for rid in ids[:3]:  # own baseline, a same-length baseline, a named baseline
        assert cached_validation(rid) == svc.validator.validate(rid).to_json()
    assert cached_validation(ids[3]) is None  # never validated
    assert cached_validation("run_none") is None  # the full path says NotFound
    assert cached_validation(ids[0], "v999") is None  # the full path names the versions
    with svc.catalog.session() as s:  # mended: the old verdict is not served
        edit_run(s, ids[1], {"operator": "bo"}, who="test")
    assert cached_validation(ids[1]) is None


def test_declines_what_it_cannot_read_as_the_full_path(catalogued, tmp_path, monkeypatch):
    svc, _ = catalogued
    assert runs_page(limit=5, offset=0, sort="-nope") is None  # the full path refuses the key
    with open_lite("postgresql+psycopg://u@h/db", svc.settings.data_dir) as cat:
        assert cat is None
    with open_lite(catalog_url(), tmp_path) as cat:  # another data folder (no identity file)
        assert cat is None
    with open_lite(f"sqlite:///{tmp_path}/absent.sqlite", svc.settings.data_dir) as cat:
        assert cat is None
    stale = tmp_path / "stale.sqlite"
    src = sqlite3.connect(catalog_url().removeprefix("sqlite:///"))
    dst = sqlite3.connect(stale)
    src.backup(dst)
    dst.execute("UPDATE alembic_version SET version_num = '0001'")
    dst.commit()
    src.close()
    dst.close()
    with open_lite(f"sqlite:///{stale}", svc.settings.data_dir) as cat:
        assert cat is None  # the full path migrates it first


def test_settings_env_finds_the_catalog_settings_finds(tmp_path, monkeypatch):
    cfg = tmp_path / "mrlab.toml"
    cfg.write_text(f'[mrlab]\ndata_dir = "{tmp_path / "from_toml"}"\n')
    cases = [{}, {"MRLAB_DATA_DIR": str(tmp_path / "env")}, {"mrlab_data_dir": str(tmp_path / "lower")},
             {"MRLAB_CONFIG_FILE": str(cfg)}, {"MRLAB_CONFIG_FILE": str(cfg), "MRLAB_DATA_DIR": str(tmp_path / "e2")},
             {"MRLAB_DATABASE_URL": "postgresql+psycopg://u@h/db"}, {"MRLAB_DATABASE_URL": ""}]
    for env in cases:
        for k in ("MRLAB_DATA_DIR", "mrlab_data_dir", "MRLAB_CONFIG_FILE", "MRLAB_DATABASE_URL"):
            monkeypatch.delenv(k, raising=False)
        for k, v in env.items():
            monkeypatch.setenv(k, v)
        assert catalog_url() == get_settings().catalog_url, env
