"""The catalog suite, on SQLite and on PostgreSQL: migrations, tokens, runs and their
queries, validation history, and ingest idempotence under concurrent duplicate uploads."""

from __future__ import annotations

import threading

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext

from mrlab.errors import Forbidden, NotFound, Unauthorized
from mrlab.ingest.meta import RunMeta
from mrlab.services.ingest import Ingestor
from mrlab.store.catalog import Catalog
from mrlab.store.catalog.runs import RunFilter, get_run, list_runs
from mrlab.store.catalog.tables import Base
from mrlab.store.catalog.tokens import authenticate, create_token, require, revoke_token
from mrlab.store.catalog.validations import history, save_validation
from mrlab.store.files import LocalStore
from mrlab.validate import ValidationResult, Verdict
from tests.helpers import bench_csv


@pytest.fixture
def catalog(catalog_url):
    cat = Catalog(catalog_url)
    yield cat
    cat.dispose()


@pytest.fixture
def ingestor(catalog, tmp_path):
    return Ingestor(catalog, LocalStore(tmp_path / "data"))


def ingest(ingestor, tmp_path, name, n=300, seed=0, **meta):
    p = tmp_path / name
    p.write_bytes(bench_csv(n, seed=seed))
    meta.setdefault("rig", "rig-a")
    return ingestor.ingest(ingestor.accept_path(p), RunMeta(**meta)).run_id


def test_migrations_match_models(catalog):
    with catalog.engine.connect() as conn:
        assert compare_metadata(MigrationContext.configure(conn), Base.metadata) == []


def test_tokens(catalog):
    bearer, row = create_token(catalog, "rig-a", "read,upload")
    tok = authenticate(catalog, f"Bearer {bearer}")
    require(tok, "upload")
    with pytest.raises(Forbidden):
        require(tok, "drive")
    with pytest.raises(Unauthorized):
        authenticate(catalog, f"Bearer {bearer}x")
    revoke_token(catalog, row.id)
    with pytest.raises(Unauthorized):
        authenticate(catalog, f"Bearer {bearer}")


def test_runs_filters_and_pages(ingestor, catalog, tmp_path):
    ids = [ingest(ingestor, tmp_path, f"r{i}.csv", seed=i, rig="rig-a" if i % 2 else "rig-b",
                  kind="trapezoid" if i < 3 else "chirp", tags=["nightly"] if i == 4 else [],
                  clock_epoch_ns=1_700_000_000_000_000_000 + i * 10**12) for i in range(6)]
    with catalog.session() as s:
        page, total = list_runs(s, RunFilter(), limit=4)
        assert total == 6 and [r.id for r in page] == ids[::-1][:4]  # newest first
        page2, _ = list_runs(s, RunFilter(), limit=4, offset=4)
        assert [r.id for r in page2] == ids[::-1][4:]
        assert list_runs(s, RunFilter(rig="rig-a"))[1] == 3
        assert list_runs(s, RunFilter(kind="chirp", rig="rig-b"))[1] == 1  # i = 4
        assert [r.id for r in list_runs(s, RunFilter(tag="nightly"))[0]] == [ids[4]]
        assert list_runs(s, RunFilter(start_after_ns=1_700_000_000_000_000_000 + 3 * 10**12))[1] == 3
        run = get_run(s, ids[0])
        assert {c.topic for c in run.channels} >= {"/slave/actuators", "/lines/pressure"}
        with pytest.raises(NotFound):
            get_run(s, "run_nope")


def test_validation_history(ingestor, catalog, tmp_path):
    rid = ingest(ingestor, tmp_path, "v.csv")
    for version, status in (("v1", "pass"), ("v2", "fail")):
        res = ValidationResult("trapezoid", False, "given", version,
                               [Verdict("tracking.rms_error", ("A5",), status, 1e-3, 2e-3, "m", 1e-3, 0, 1,
                                        "" if status == "pass" else "too large", version)])
        with catalog.session() as s:
            save_validation(s, rid, res, spec_digest=version * 8)
    with catalog.session() as s:
        h = history(s, rid)
        assert [v.spec_version for v in h] == ["v2", "v1"]
        assert get_run(s, rid).verdict == "fail"
        assert list_runs(s, RunFilter(verdict="fail"))[1] == 1


def test_concurrent_duplicate_uploads_make_one_run(ingestor, catalog, tmp_path):
    p = tmp_path / "dup.csv"
    p.write_bytes(bench_csv(2000, seed=9))
    ups = [ingestor.accept_path(p) for _ in range(4)]
    results, errors = [], []

    def go(up):
        try:
            results.append(ingestor.ingest(up, RunMeta(rig="rig-a")))
        except Exception as exc:  # collected, asserted below
            errors.append(exc)

    threads = [threading.Thread(target=go, args=(u,)) for u in ups]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert len({r.run_id for r in results}) == 1
    assert sum(r.created for r in results) == 1
    with catalog.session() as s:
        assert list_runs(s, RunFilter())[1] == 1
