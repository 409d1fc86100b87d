"""The validation executors: the process pool validates into the shared catalog exactly
as the in-process executor does, and errors come back as outcomes, not exceptions."""

from __future__ import annotations

import json
from functools import partial

import pytest
from sqlalchemy import select

from mrlab.errors import MrlabError
from mrlab.report import NightlyOptions, run_nightly
from mrlab.report.executor import InProcessExecutor, ProcessPoolValidationExecutor, make_executor
from mrlab.store.catalog.tables import Validation
from tests.report.crash import always_die, die_on
from tests.report.seed import DAY_NS, T0_NS, add_run


def test_process_pool_writes_the_same_verdicts_as_in_process(services, tmp_path):
    ids = [add_run(services, tmp_path, "bench-a", (0.8 + 0.1 * d) * 1e-3, T0_NS + d * DAY_NS) for d in range(4)]
    pool = ProcessPoolValidationExecutor(services.catalog.url, services.store.data_dir, workers=2, chunk=1)
    try:
        outs = {o.run_id: o for o in pool.validate_many(ids + ["run_missing"], None)}
    finally:
        pool.close()
    assert set(outs) == set(ids) | {"run_missing"}
    assert all(outs[i].status == "pass" and not outs[i].cached for i in ids)  # no IMU: kinematics n/a
    assert outs["run_missing"].status is None and "NotFound" in outs["run_missing"].error
    again = list(InProcessExecutor(services.validator).validate_many(ids, None))
    assert all(o.cached for o in again)  # the pool's verdicts are the cache of everyone else
    with services.catalog.session() as s:
        dz = dict(s.execute(select(Validation.run_id, Validation.id).where(Validation.run_id.in_(ids))).all())
    assert set(dz) == set(ids)
    by_run = {i: services.validator.validate(i).verdicts for i in ids}
    for d, i in enumerate(ids):
        v = {x["check_id"]: x for x in by_run[i]}["motion_transmission.dead_zone"]
        assert v["value"] == pytest.approx((0.8 + 0.1 * d) * 1e-3, abs=1e-6)  # the seeded dead zone


def test_make_executor_choices(services):
    assert isinstance(make_executor(services, 1), InProcessExecutor)
    assert isinstance(make_executor(services, None, expected_runs=3), InProcessExecutor)  # not worth a spawn
    ex = make_executor(services, 2)
    assert isinstance(ex, ProcessPoolValidationExecutor) and ex._pool is None  # nothing spawned until needed
    ex.close()
    with pytest.raises(ValueError, match="workers"):
        make_executor(services, 0)
    with pytest.raises(ValueError, match="workers"):
        ProcessPoolValidationExecutor(services.catalog.url, services.store.data_dir, workers=1)


def test_a_worker_that_dies_fails_its_run_and_the_night_goes_on(services, seeded, tmp_path):
    """A worker process killed while validating one run (os._exit mid-task, as a segfault or
    the OOM killer would) breaks the pool: that run is failed with the reason, the pool is
    rebuilt, every other run is validated, and the report is written."""
    ids = [i for rig in seeded.values() for i in rig]
    doomed = seeded["bench-a"][2]
    pool = ProcessPoolValidationExecutor(services.catalog.url, services.store.data_dir, workers=2, chunk=3,
                                         task=partial(die_on, doomed))
    try:
        result = run_nightly(services, NightlyOptions(date="2026-12-07", out_dir=tmp_path / "out"), executor=pool)
    finally:
        pool.close()
    assert pool.pool_breaks >= 2  # the night's pool, then the isolated task of three runs
    runs = {r.run_id: r for r in result.report.runs}
    assert set(runs) == set(ids)
    assert runs[doomed].status == "error"
    assert runs[doomed].error == "validation worker died (exit code 137) while validating this run"
    assert all(runs[i].status != "error" for i in ids if i != doomed)
    assert result.report.n_validated == len(ids) - 1
    assert result.exit_code == 1
    data = json.loads(result.paths["json"].read_text())
    assert [r["run_id"] for r in data["runs"] if r["status"] == "error"] == [doomed]
    assert "validation worker died (exit code 137)" in result.paths["html"].read_text()
    assert list(InProcessExecutor(services.validator).validate_many([doomed], None))[0].status  # not a bad run


def test_a_pool_that_keeps_breaking_stops_the_night(services, tmp_path):
    ids = [add_run(services, tmp_path, "bench-a", 0.8e-3, T0_NS + d * DAY_NS) for d in range(3)]
    pool = ProcessPoolValidationExecutor(services.catalog.url, services.store.data_dir, workers=2, chunk=1,
                                         task=always_die)
    try:
        with pytest.raises(MrlabError, match="broke 3 times in a row"):
            list(pool.validate_many(ids, None))
    finally:
        pool.close()


def test_a_worker_that_cannot_open_the_catalog_fails_its_runs_not_the_night(tmp_path):
    """The pool initializer no longer breaks the pool: the task reports why, per run."""
    pool = ProcessPoolValidationExecutor(f"sqlite:///{tmp_path / 'absent.db'}", tmp_path, workers=2, chunk=2)
    try:
        outs = list(pool.validate_many(["r1", "r2", "r3"], None))
    finally:
        pool.close()
    assert sorted(o.run_id for o in outs) == ["r1", "r2", "r3"]
    assert all(o.status is None and "not found on worker host" in o.error for o in outs)
    assert pool.pool_breaks == 0


def test_the_report_records_which_executor_ran(services, tmp_path):
    add_run(services, tmp_path, "bench-a", 0.8e-3, T0_NS)
    res = run_nightly(services, NightlyOptions(date="2026-12-02", workers=1, formats=("json", "html")))
    assert res.report.options["executor"] == "inprocess"
    assert json.loads(res.paths["json"].read_text())["options"]["executor"] == "inprocess"
    assert "Validated by the inprocess executor." in res.paths["html"].read_text()
    add_run(services, tmp_path, "bench-a", 0.8e-3, T0_NS + DAY_NS)
    pool = ProcessPoolValidationExecutor(services.catalog.url, services.store.data_dir, workers=2)
    try:
        res = run_nightly(services, NightlyOptions(date="2026-12-03", formats=("json",)), executor=pool)
    finally:
        pool.close()
    assert json.loads(res.paths["json"].read_text())["options"]["executor"] == "local"


def test_dask_executor_is_exported_without_importing_distributed_and_labelled():
    import subprocess
    import sys

    code = ("import sys, mrlab.report as r; assert 'distributed' not in sys.modules, 'slow import'; "
            "assert 'DaskValidationExecutor' in r.__all__ and 'DaskValidationExecutor' in dir(r); "
            "from mrlab.report import DaskValidationExecutor as D; "
            "from mrlab.report.dask_executor import DaskValidationExecutor as E; assert D is E")
    pytest.importorskip("distributed")
    subprocess.run([sys.executable, "-c", code], check=True)
    from mrlab.report import DaskValidationExecutor
    from mrlab.report.executor import WorkerConfig

    cfg = WorkerConfig("sqlite:///x.db", "/data")
    assert DaskValidationExecutor(cfg).label == "dask-local"
    assert DaskValidationExecutor(cfg, address="tcp://sched.lab:8786").label == "dask://sched.lab:8786"
