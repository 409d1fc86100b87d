"""Report fixtures: a fresh service, and a catalog seeded with six days of runs on two rigs."""

from __future__ import annotations

import pytest

from mrlab.services import Services
from mrlab.settings import Settings
from tests.report.seed import A_DEAD_ZONES, B_DEAD_ZONES, DAY_NS, T0_NS, add_run


@pytest.fixture
def settings(tmp_path) -> Settings:
    return Settings(data_dir=tmp_path / "data", auto_validate=False)


@pytest.fixture
def services(settings):
    svc = Services(settings)
    yield svc
    svc.shutdown()


@pytest.fixture
def seeded(services, tmp_path) -> dict[str, list[str]]:
    """Six days of runs on two rigs; returns the run ids per rig, in day order."""
    ids: dict[str, list[str]] = {"bench-a": [], "bench-b": []}
    for day, (a, b) in enumerate(zip(A_DEAD_ZONES, B_DEAD_ZONES)):
        ids["bench-a"].append(add_run(services, tmp_path, "bench-a", a, T0_NS + day * DAY_NS))
        ids["bench-b"].append(add_run(services, tmp_path, "bench-b", b, T0_NS + day * DAY_NS + 3600 * 10**9))
    return ids
