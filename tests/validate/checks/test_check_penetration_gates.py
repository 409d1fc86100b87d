"""C1 validity gates: too few trials and a reduction within k standard errors of its limit
are inconclusive, never pass; a quantity whose column is absent is not_applicable.
Known truth: trials of given peaks (reduction = 1 - mean assisted / mean unassisted)."""

import pytest
from vruns import penetration_trials_run, verdicts_of

from mrlab.validate import load_spec, validate_run
from mrlab.validate.spec import parse_spec, specs_dir


def test_clear_reduction_over_several_trials_passes(spec2):
    run = penetration_trials_run([(1.97, 0.0), (2.0, 0.0), (1.2, 20.0), (1.25, 20.0)])
    g = verdicts_of(validate_run(run, spec2), "penetration")
    v = g["mean_force_reduction"]
    assert v.status == "pass" and v.value == pytest.approx(1 - 1.225 / 1.985, abs=0.03)
    assert v.details["reduction_se"] > 0 and v.details["baseline_trials"] == 2


def test_reduction_straddling_its_limit_is_inconclusive(spec2):
    # mean reduction ~0.25 (the C1 limit) with a wide spread of the trials
    run = penetration_trials_run([(1.6, 0.0), (2.4, 0.0), (1.1, 20.0), (1.9, 20.0)])
    v = verdicts_of(validate_run(run, spec2), "penetration")["mean_force_reduction"]
    assert v.status == "inconclusive" and "straddles the limit" in v.reason and abs(v.value - 0.25) < 0.05


def test_too_few_trials_is_inconclusive():
    text = (specs_dir() / "v2.toml").read_text().replace("min_trials = 1 ", "min_trials = 2 ")
    spec = parse_spec(text.replace('version = "v2"', 'version = "v9"'))
    run = penetration_trials_run([(1.97, 0.0), (1.2, 20.0)])
    g = verdicts_of(validate_run(run, spec), "penetration")
    assert all(v.status == "inconclusive" and "too few trials" in v.reason for v in g.values())


def test_missing_pressure_column_is_not_applicable(spec2):
    run = penetration_trials_run([(1.97, 0.0), (1.2, 20.0)])
    del run.topics["/lines/pressure"]
    g = verdicts_of(validate_run(run, spec2), "penetration")
    assert g["mean_pressure_reduction"].status == "not_applicable" and "line3" in g["mean_pressure_reduction"].reason
    assert g["mean_force_reduction"].status == "pass"


def test_v1_has_no_coverage_gate():
    run = penetration_trials_run([(1.6, 0.0), (2.4, 0.0), (1.1, 20.0), (1.9, 20.0)])
    v = verdicts_of(validate_run(run, load_spec("v1")), "penetration")["mean_force_reduction"]
    assert v.status in ("pass", "fail")
