"""specs/v2.toml: the default; A5/A6 by water line length (interpolated, none outside the
table, the base figure when no length is known); v1 kept as it was."""

import pytest
from vruns import trapezoid_run, verdicts_of

from mrlab.errors import SpecError
from mrlab.units import FT_M
from mrlab.validate import load_spec, validate_run
from mrlab.validate.spec import parse_spec, spec_versions


def test_v2_is_the_default_and_v1_stays():
    assert load_spec().version == "v2" and spec_versions()[:2] == ["v1", "v2"]
    v1 = load_spec("v1")
    assert v1.groups["frequency_response"].rules["bandwidth"].by_length is None


@pytest.mark.parametrize("ft, bw, delay", [(15, 1.0, 0.1), (40, 1.0, 0.1), (45, 0.889, 0.1125), (42.5, 0.9445, 0.10625)])
def test_a6_rules_by_line_length(ft, bw, delay):
    g = load_spec("v2").groups["frequency_response"]
    assert g.rules["bandwidth"].for_length(ft * FT_M).lo == pytest.approx(bw, abs=1e-4)
    assert g.rules["delay"].for_length(ft * FT_M).hi == pytest.approx(delay, abs=1e-4)


def test_every_length_point_cites_its_source():
    for g in load_spec("v2").groups.values():
        for r in g.rules.values():
            if r.by_length is not None:
                assert all(s.startswith("derived") or any(i in s for i in r.spec_ids) for s in r.by_length.source), r.check_id


def _lagging(ft):
    run = trapezoid_run(pole_hz=0.75, delay_s=0.12)  # lag ~0.32 s: beyond 40 ft's limit, inside 45 ft's
    if ft is not None:
        run.metadata["tubing_length_m"] = str(ft * FT_M)
    return run


def test_a5_lag_judged_at_the_runs_line_length():
    v2 = load_spec("v2")
    at45 = verdicts_of(validate_run(_lagging(45), v2), "dynamic_tracking")["lag"]
    at40 = verdicts_of(validate_run(_lagging(40), v2), "dynamic_tracking")["lag"]
    assert at45.value == at40.value and 0.31 < at45.value < 0.34
    assert at45.status == "pass" and at45.details["line_length_m"] == pytest.approx(45 * FT_M)
    assert at40.status == "fail"
    unknown = verdicts_of(validate_run(_lagging(None), v2), "dynamic_tracking")["lag"]
    assert unknown.status == "fail" and "unknown" in unknown.details["length_rule"]
    v1 = verdicts_of(validate_run(_lagging(45), load_spec("v1")), "dynamic_tracking")["lag"]
    assert v1.status == "fail"  # v1 applies the 40 ft figure at every length


def test_outside_the_table_is_inconclusive():
    v = verdicts_of(validate_run(_lagging(60), load_spec("v2")), "dynamic_tracking")["lag"]
    assert v.status == "inconclusive" and "no dynamic_tracking.lag rule for a 18.3 m line" in v.reason


BASE = """
version = "v9"
[groups.dynamic_tracking]
kinds = ["trapezoid"]
[groups.dynamic_tracking.params]
min_range_m = 5e-3
max_lag_s = 1.0
min_lag_corr = 0.9
[groups.dynamic_tracking.verdicts.lag]
spec_ids = ["A5"]
unit = "s"
limit = "max"
threshold = 0.26
[groups.dynamic_tracking.verdicts.lag.by_length]
"""


@pytest.mark.parametrize("table, match", [
    ('length_m = [5.0, 4.0]\nthreshold = [0.2, 0.3]\nsource = ["derived", "derived"]', "increasing"),
    ('length_m = [4.0, 5.0]\nthreshold = [0.2]\nsource = ["derived", "derived"]', "one threshold per length"),
    ('length_m = [4.0, 5.0]\nthreshold = [0.2, 0.3]\nsource = ["derived"]', "where each point"),
    ('length_m = [4.0, 5.0]\nthreshold = [0.2, 0.3]\nsource = ["a", "b"]\nmode = "cubic"', "interpolate"),
    ('length_m = [4.0]\nthreshold = [0.2]\nsource = ["x"]\nwhat = 1', "unknown keys"),
])
def test_bad_length_tables_are_refused(table, match):
    with pytest.raises(SpecError, match=match):
        parse_spec(BASE + table)


def test_banded_rule():
    spec = parse_spec(BASE + 'length_m = [4.0, 8.0, 12.0]\nthreshold = [0.2, 0.3, 0.4]\nmode = "band"\n'
                             'source = ["derived", "derived", "derived"]')
    r = spec.groups["dynamic_tracking"].rules["lag"]
    assert r.for_length(7.9).hi == 0.2 and r.for_length(8.0).hi == 0.3 and r.for_length(12.0).hi == 0.4
    assert r.for_length(12.5) is None
