"""Nightly validation on a real Dask LocalCluster (2 worker processes): the same report as
in this process, broken runs and broken tasks become failed outcomes, the id stream is
read in a bounded window, and an unreachable scheduler is a clear MrlabError (CLI exit 7, unavailable)."""

from __future__ import annotations

import json

import pytest
from pydantic import ValidationError

distributed = pytest.importorskip("distributed")

from mrlab.cli import exits  # noqa: E402
from mrlab.cli.main import main  # noqa: E402
from mrlab.errors import (  # noqa: E402
    ExecutorUnavailable,
    InvalidRequest,
)
from mrlab.report import (  # noqa: E402
    NightlyOptions,
    dask_executor,
    run_nightly,
)
from mrlab.report.dask_executor import DaskValidationExecutor  # noqa: E402
from mrlab.report.executor import (  # noqa: E402
    InProcessExecutor,
    WorkerConfig,
    _validate_chunk,
    make_executor,
    parse_executor,
)
from mrlab.services import Services  # noqa: E402
from mrlab.settings import Settings  # noqa: E402
from mrlab.store.catalog.tables import Run  # noqa: E402
from tests.report.seed import A_DEAD_ZONES, B_DEAD_ZONES, DAY_NS, T0_NS, add_run  # noqa: E402

UNREACHABLE = "dask://127.0.0.1:9"  # discard port: nothing listens


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as c:
        yield c


@pytest.fixture
def address(cluster) -> str:
    return "dask://" + cluster.scheduler_address.removeprefix("tcp://")


def _seed(svc: Services, tmp) -> list[str]:
    ids = []
    for day, (a, b) in enumerate(zip(A_DEAD_ZONES, B_DEAD_ZONES)):
        ids.append(add_run(svc, tmp, "bench-a", a, T0_NS + day * DAY_NS))
        ids.append(add_run(svc, tmp, "bench-b", b, T0_NS + day * DAY_NS + 3600 * 10**9))
    return ids


def _comparable(path) -> dict:
    doc = json.loads(path.read_text())
    del doc["created_at"], doc["options"]  # the wall clock and the executor's own options
    return doc


def test_nightly_on_the_cluster_gives_the_in_process_report(services, tmp_path, address):
    here = Services(Settings(data_dir=tmp_path / "here" / "data", auto_validate=False))
    try:
        (tmp_path / "here").mkdir(exist_ok=True)
        ids = _seed(here, tmp_path / "here")
        assert _seed(services, tmp_path) == ids  # same bytes, same run ids in both catalogs
        local = run_nightly(here, NightlyOptions(date="2026-12-07", executor="inprocess"))
    finally:
        here.shutdown()
    res = run_nightly(services, NightlyOptions(date="2026-12-07", executor=address))
    assert res.report.n_validated == len(ids) and not res.report.errors
    assert [g.run_id for g in res.report.regressions] == [ids[10]]  # bench-a day 6: the injected drift
    assert _comparable(res.paths["json"]) == _comparable(local.paths["json"])
    again = list(InProcessExecutor(services.validator).validate_many(ids, None))
    assert all(o.cached and o.error is None for o in again)  # the workers' verdicts are everyone's cache


def test_a_run_that_errors_is_a_failed_outcome(services, tmp_path, address):
    ok = add_run(services, tmp_path, "bench-a", 0.8e-3, T0_NS)
    broken = add_run(services, tmp_path, "bench-a", 0.8e-3, T0_NS + DAY_NS)
    with services.catalog.session() as s:
        (services.settings.data_dir / s.get(Run, broken).mcap_path).unlink()
    ex = make_executor(services, executor=address)
    assert isinstance(ex, DaskValidationExecutor)
    try:
        outs = {o.run_id: o for o in ex.validate_many([ok, broken, "run_missing"], None)}
    finally:
        ex.close()
    assert outs[ok].status == "pass" and outs[ok].error is None  # no IMU: kinematics not_applicable
    assert outs[broken].status is None and ("FileNotFoundError" in outs[broken].error
                                             or "No such file" in outs[broken].error)
    assert outs["run_missing"].status is None and "NotFound" in outs["run_missing"].error
    res = run_nightly(services, NightlyOptions(date="2026-12-03", executor=address))
    assert res.exit_code == 1 and {e.run_id for e in res.report.errors} == {broken}


def test_a_task_that_cannot_open_the_catalog_fails_its_runs_not_the_night(tmp_path, cluster):
    config = WorkerConfig(f"sqlite:///{tmp_path / 'absent.sqlite'}", str(tmp_path))
    ex = DaskValidationExecutor(config, address=cluster.scheduler_address, chunk=2)
    try:
        outs = list(ex.validate_many(["run_a", "run_b", "run_c"], None))
    finally:
        ex.close()
    assert sorted(o.run_id for o in outs) == ["run_a", "run_b", "run_c"]
    assert all(o.status is None and "not found on worker host" in o.error for o in outs)
    assert not (tmp_path / "absent.sqlite").exists()  # no empty catalog left behind


def test_run_ids_are_read_in_a_bounded_window(services, tmp_path, cluster):
    ids = [add_run(services, tmp_path, "bench-a", 0.8e-3, T0_NS + d * DAY_NS) for d in range(6)]
    pulled = []

    def stream():
        for rid in ids:
            pulled.append(rid)
            yield rid

    ex = DaskValidationExecutor(WorkerConfig.of(services), address=cluster.scheduler_address, chunk=1, window=2)
    try:
        it = ex.validate_many(stream(), None)
        first = next(it)
        assert len(pulled) <= 4  # window (2) + one refill + one read ahead, never the whole stream
        rest = list(it)
    finally:
        ex.close()
    assert sorted([first.run_id] + [o.run_id for o in rest]) == sorted(ids)


def test_worker_with_another_spec_validates_nothing(services, tmp_path):
    rid = add_run(services, tmp_path, "bench-a", 0.8e-3, T0_NS)
    [out] = _validate_chunk(WorkerConfig.of(services), [rid], None, "0" * 64)  # as a worker would run it
    assert out.status is None and "differs from the caller's" in out.error


def test_unreachable_scheduler_is_a_clear_error(services, tmp_path, monkeypatch):
    monkeypatch.setattr(dask_executor, "CONNECT_TIMEOUT_S", 1.0)
    add_run(services, tmp_path, "bench-a", 0.8e-3, T0_NS)
    with pytest.raises(ExecutorUnavailable, match=r"tcp://127\.0\.0\.1:9 unavailable: cannot connect within 1 s"):
        run_nightly(services, NightlyOptions(date="2026-12-02", executor=UNREACHABLE))


def test_cli_executor_option(services, settings, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("MRLAB_DATA_DIR", str(settings.data_dir))
    monkeypatch.setattr(dask_executor, "CONNECT_TIMEOUT_S", 1.0)
    add_run(services, tmp_path, "bench-a", 0.8e-3, T0_NS)
    assert main(["nightly", "--executor", UNREACHABLE]) == exits.UNAVAILABLE
    assert "validation executor dask scheduler tcp://127.0.0.1:9 unavailable" in capsys.readouterr().err
    assert main(["nightly", "--executor", "ray://x:1"]) == exits.BAD_INPUT
    assert "executor: must be local, inprocess, dask-local or dask://host:port" in capsys.readouterr().err


def test_executor_setting_and_parsing(services, monkeypatch):
    assert parse_executor("dask://sched.lab:8786") == ("dask", "tcp://sched.lab:8786")
    assert parse_executor("dask-local") == ("dask-local", None)
    for bad in ("dask://host", "dask://host:0", "ray://host:1", ""):
        with pytest.raises(InvalidRequest, match="executor"):
            parse_executor(bad)
    monkeypatch.setenv("MRLAB_NIGHTLY_EXECUTOR", "dask-local")
    assert Settings().nightly_executor == "dask-local"
    monkeypatch.setenv("MRLAB_NIGHTLY_EXECUTOR", "spark")
    with pytest.raises(ValidationError, match="nightly_executor"):
        Settings()
    services.settings.nightly_executor = "dask-local"
    ex = make_executor(services, 2)
    assert isinstance(ex, DaskValidationExecutor) and ex.workers == 2 and ex.client is None  # nothing started yet
    ex.close()
    assert isinstance(make_executor(services, 2, executor="inprocess"), InProcessExecutor)
