"""Catalog side of mending: edit_run keeps metadata, columns and tags together and writes
one audit row per changed field; a validation is cached per metadata digest."""

from __future__ import annotations

import json

import pytest

from mrlab.ingest.meta import RunMeta
from mrlab.services.ingest import Ingestor
from mrlab.services.validator import Validator
from mrlab.store.catalog import Catalog
from mrlab.store.catalog.runs import edit_run, get_run, mended_fields, run_audit
from mrlab.store.catalog.tables import RunTag
from mrlab.store.files import LocalStore
from tests.helpers import bench_csv


@pytest.fixture
def catalogued(tmp_path):
    cat = Catalog(f"sqlite:///{tmp_path}/c.sqlite")
    store = LocalStore(tmp_path / "data")
    ing = Ingestor(cat, store)
    p = tmp_path / "r.csv"
    p.write_bytes(bench_csv(1200))
    rid = ing.ingest(ing.accept_path(p), RunMeta(rig="rig-a", kind="staircase", tags="nightly,a")).run_id
    yield cat, store, rid
    cat.dispose()


def test_edit_run_updates_metadata_columns_tags_and_audits(catalogued):
    cat, _, rid = catalogued
    with cat.session() as s:
        rows = edit_run(s, rid, {"kind": "chirp", "tubing_length_m": 9.0, "tags": ["a", "reviewed"], "fluid": None},
                        who="ana", token_id="tok1")
    assert [(r.field, r.old_value, r.new_value) for r in rows] == [
        ("kind", "staircase", "chirp"), ("tubing_length_m", None, "9.0"), ("tags", "nightly,a", "a,reviewed")]
    with cat.session() as s:
        run = get_run(s, rid)
        meta = json.loads(run.metadata_json)
        assert (run.kind, run.kind_detected, run.tubing_length_m) == ("chirp", False, 9.0)
        assert meta["kind"] == "chirp" and meta["tubing_length_m"] == "9.0" and meta["tags"] == "a,reviewed"
        assert sorted(t.tag for t in s.query(RunTag).filter_by(run_id=rid)) == ["a", "reviewed"]
        audit = run_audit(s, rid)
        assert [a.who for a in audit] == ["ana"] * 3 and all(a.token_id == "tok1" and a.at for a in audit)
        assert mended_fields(s, rid) == {"kind", "tubing_length_m", "tags"}
    with cat.session() as s:  # the same values again: nothing changes, nothing is audited
        assert edit_run(s, rid, {"kind": "chirp", "tubing_length_m": 9.0 + 1e-12}, who="bo") == []
        rows = edit_run(s, rid, {"tubing_length_m": None}, who="bo")
        assert [(r.field, r.old_value, r.new_value) for r in rows] == [("tubing_length_m", "9.0", None)]
    with cat.session() as s:
        assert get_run(s, rid).tubing_length_m is None and len(run_audit(s, rid)) == 4


def test_a_cached_validation_is_not_served_after_an_edit(catalogued):
    cat, store, rid = catalogued
    v = Validator(cat, store)
    first = v.validate(rid)
    assert v.validate(rid).cached is True
    with cat.session() as s:
        edit_run(s, rid, {"kind": "free"}, who="ana")
    after = v.validate(rid)
    assert after.cached is False and after.kind == "free" and after.id != first.id
    assert v.validate(rid).cached is True
    with cat.session() as s:  # an edit that does not change the metadata text keeps the cache
        edit_run(s, rid, {"kind": "free"}, who="ana")
    assert v.validate(rid).id == after.id
