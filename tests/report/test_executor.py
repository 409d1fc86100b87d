"""The validation executors: the process pool validates into the shared catalog exactly
as the in-process executor does, and errors come back as outcomes, not exceptions."""

from __future__ import annotations

import pytest
from sqlalchemy import select

from mrlab.report.executor import InProcessExecutor, ProcessPoolValidationExecutor, make_executor
from mrlab.store.catalog.models import Validation
from tests.report.seed import DAY_NS, T0_NS, add_run


def test_process_pool_writes_the_same_verdicts_as_in_process(services, tmp_path):
    ids = [add_run(services, tmp_path, "bench-a", (0.8 + 0.1 * d) * 1e-3, T0_NS + d * DAY_NS) for d in range(4)]
    pool = ProcessPoolValidationExecutor(services.catalog.url, services.store.data_dir, workers=2, chunk=1)
    try:
        outs = {o.run_id: o for o in pool.validate_many(ids + ["run_missing"], None)}
    finally:
        pool.close()
    assert set(outs) == set(ids) | {"run_missing"}
    assert all(outs[i].status == "inconclusive" and not outs[i].cached for i in ids)
    assert outs["run_missing"].status is None and "NotFound" in outs["run_missing"].error
    again = list(InProcessExecutor(services.validator).validate_many(ids, None))
    assert all(o.cached for o in again)  # the pool's verdicts are the cache of everyone else
    with services.catalog.session() as s:
        dz = dict(s.execute(select(Validation.run_id, Validation.id).where(Validation.run_id.in_(ids))).all())
    assert set(dz) == set(ids)
    by_run = {i: services.validator.validate(i)["verdicts"] for i in ids}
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
