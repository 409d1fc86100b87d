"""Drift of a rig's twin parameters: a stable history is never flagged, a step in trapped
air (air in a line) is flagged at the first run after it, small or insignificant changes
are not; the nightly report carries the trends and the flagged points."""

from __future__ import annotations

import json

import numpy as np

from mrlab.report.twin_section import DriftRule, twin_trends


def _row(i: int, air: float, se: float = 0.01, rig: str = "rig-a"):
    fit = {"estimates": [
        {"name": "angulation_slave_air_m3", "value": air, "se": se, "identifiable": True, "unit": "m^3"},
        {"name": "angulation_coulomb_n", "value": None, "identifiable": False, "reason": "not excited"},
        {"name": "sensor_line1_offset_pa", "value": 3.0, "se": 1.0, "identifiable": True, "unit": "Pa"}]}
    return (f"run_{i}", 10**18 + i * 10**12, rig, json.dumps({"twin_fit": json.dumps(fit)}))


def test_step_in_air_is_flagged_and_noise_is_not():
    rng = np.random.default_rng(5)
    stable = [1.2e-6 * float(np.exp(0.01 * rng.standard_normal())) for _ in range(8)]
    rows = [_row(i, v) for i, v in enumerate(stable)] + [_row(8, 1.8e-6), _row(9, 1.85e-6)]
    (trend,) = twin_trends(rows)
    assert trend.rig == "rig-a" and trend.check_id == "twin.angulation_slave_air_m3"
    flags = [p.flagged for p in trend.points]
    assert flags[:8] == [False] * 8 and flags[8] is True
    assert trend.points[8].median is not None and abs(trend.points[8].median / 1.2e-6 - 1) < 0.05


def test_small_or_uncertain_changes_are_not_drift():
    rows = [_row(i, 1.2e-6) for i in range(5)] + [_row(5, 1.26e-6)]  # 5 %: significant, but below min_rel
    assert not any(p.flagged for p in twin_trends(rows)[0].points)
    rows = [_row(i, 1.2e-6, se=0.3) for i in range(5)] + [_row(5, 1.6e-6, se=0.3)]  # 33 % within wide intervals
    assert not any(p.flagged for p in twin_trends(rows)[0].points)
    rows = [_row(i, 1.2e-6) for i in range(5)] + [_row(5, 1.6e-6)]
    assert twin_trends(rows, DriftRule(min_rel=0.5))[0].points[-1].flagged is False


def test_rigs_apart_and_bad_metadata_skipped():
    rows = [_row(i, 1.2e-6, rig="a") for i in range(3)] + [_row(i, 2e-6, rig="b") for i in range(3)]
    rows.append(("run_x", 0, "a", "not json"))
    trends = twin_trends(rows)
    assert sorted(t.rig for t in trends) == ["a", "b"] and all(not p.flagged for t in trends for p in t.points)
