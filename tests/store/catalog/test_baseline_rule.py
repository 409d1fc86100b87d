"""The baseline rule (`store.catalog.lite.baseline_id`) answers the same on the ORM path
(the validator, the nightly report) and the light sqlite3 path (`mrlab validate`'s
cached read): same rig, same kind, through the same line; a run whose kind is not known
yet gets no baseline (two unknown kinds are not one kind); a named `baseline_run` wins."""

from __future__ import annotations

import json

import pytest

from mrlab.ingest.meta import RunMeta
from mrlab.services import Services
from mrlab.settings import get_settings
from mrlab.settings_env import catalog_url
from mrlab.store.catalog.lite import baseline_id, open_lite
from mrlab.store.catalog.runs import get_run, run_metadata, sql_scalar
from tests.helpers import bench_csv

METAS = {  # name -> metadata; clock epochs order the runs (the newest baseline wins)
    "b_stair": dict(rig="rig-x", kind="staircase", tags=["baseline"], clock_epoch_ns=1_000_000_000_000),
    "b_none": dict(rig="rig-x", tags=["baseline"], clock_epoch_ns=2_000_000_000_000),
    "r_stair": dict(rig="rig-x", kind="staircase", clock_epoch_ns=3_000_000_000_000),
    "r_none": dict(rig="rig-x", clock_epoch_ns=3_100_000_000_000),
    "r_named": dict(rig="rig-x", clock_epoch_ns=3_200_000_000_000),
    "r_other_rig": dict(rig="rig-y", kind="staircase", clock_epoch_ns=3_300_000_000_000),
}


@pytest.fixture(scope="module")
def catalogued(tmp_path_factory):
    data = tmp_path_factory.mktemp("baseline") / "data"
    mp = pytest.MonkeyPatch()
    mp.setenv("MRLAB_DATA_DIR", str(data))
    svc = Services(get_settings(auto_validate=False))  # kinds stay as given: none detected
    ids = {}
    for i, (name, meta) in enumerate(METAS.items()):
        p = data.parent / f"{name}.csv"
        p.write_bytes(bench_csv(300 + 50 * i))
        if name == "r_named":
            meta = dict(meta, baseline_run=ids["b_stair"])
        ids[name] = svc.ingest_now(svc.ingestor.accept_path(p), RunMeta(**meta), None).run_id
    yield svc, ids
    svc.shutdown()
    mp.undo()


def _both_paths(svc: Services, run_id: str) -> tuple[str | None, str | None]:
    with svc.catalog.session() as s:
        run = get_run(s, run_id)
        full = baseline_id(sql_scalar(s), run, {t.tag for t in run.tags}, run_metadata(run))
        assert svc.validator._baseline_id(s, run, run_metadata(run)) == full  # the validator's own call
    with open_lite(catalog_url(), svc.settings.data_dir) as cat:
        assert cat is not None
        row = cat.run(run_id)
        light = baseline_id(cat.scalar, row, {t.tag for t in row.tags}, json.loads(row.metadata_json or "{}"))
    return full, light


@pytest.mark.parametrize("name, expected", [
    ("r_stair", "b_stair"),  # same rig and kind (the newer kind-less baseline is not its kind)
    ("r_none", None),  # kind unknown: no baseline, though a kind-less baseline of the rig exists
    ("r_named", "b_stair"),  # baseline_run named: it wins, kind or not
    ("r_other_rig", None),  # another rig's baselines never pair
    ("b_none", None),  # a baseline has none of its own
])
def test_both_paths_pair_the_same(catalogued, name, expected):
    svc, ids = catalogued
    want = ids[expected] if expected else None
    assert _both_paths(svc, ids[name]) == (want, want)
