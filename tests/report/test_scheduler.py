"""The in-service scheduler: next run times, one report when its time comes, a clean stop."""

from __future__ import annotations

import time
from datetime import UTC, datetime

import pytest

from mrlab.report import NightlyOptions, NightlyScheduler
from mrlab.report.nightly import list_reports
from mrlab.report.scheduler import next_run, parse_at
from tests.report.seed import T0_NS, add_run


def test_next_run_known_answers():
    at = parse_at("02:00")
    assert next_run(datetime(2026, 12, 13, 1, 59, tzinfo=UTC), at) == datetime(2026, 12, 13, 2, 0, tzinfo=UTC)
    assert next_run(datetime(2026, 12, 13, 2, 0, tzinfo=UTC), at) == datetime(2026, 12, 14, 2, 0, tzinfo=UTC)
    assert next_run(datetime(2026, 12, 31, 23, 0, tzinfo=UTC), at) == datetime(2027, 1, 1, 2, 0, tzinfo=UTC)
    with pytest.raises(ValueError, match="at must be"):
        parse_at("2am")
    with pytest.raises(ValueError, match="timezone"):
        next_run(datetime(2026, 12, 13), at)


def test_scheduler_runs_at_its_time_and_stops(services, tmp_path):
    add_run(services, tmp_path, "bench-a", 0.8e-3, T0_NS)
    real0 = datetime.now(UTC)
    fake0 = datetime(2026, 12, 13, 1, 59, 59, 700_000, tzinfo=UTC)  # 0.3 s before 02:00
    clock = lambda: fake0 + (datetime.now(UTC) - real0)  # noqa: E731
    sch = NightlyScheduler(services, at="02:00", options=NightlyOptions(date="2026-12-13", workers=1), clock=clock)
    sch.start()
    with pytest.raises(RuntimeError, match="already running"):
        sch.start()
    deadline = time.monotonic() + 30
    while sch.runs == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert sch.runs == 1 and sch.last_error is None and sch.last_result is not None
    assert sch.next_run() == datetime(2026, 12, 14, 2, 0, tzinfo=UTC)
    sch.stop(timeout_s=5)
    assert not sch.running and [r.date for r in list_reports(services.catalog)] == ["2026-12-13"]


def test_a_failing_night_is_kept_not_raised(services):
    sch = NightlyScheduler(services, options=NightlyOptions(spec_version="v99", workers=1))
    assert sch.run_once() is None and "v99" in sch.last_error and sch.runs == 1
