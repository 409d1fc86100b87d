"""Regression rules: trailing medians and drift flags on series with known answers, and a
property check against a naive loop."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrlab.report.regress import DriftRule, drift, trailing_median


def test_trailing_median_known_answer():
    v = np.array([1.0, 2.0, 3.0, 10.0, 4.0, 5.0])
    med, count = trailing_median(v, trailing=3, min_history=2)
    # position 0, 1 have 0 and 1 prior values (< 2): undecided; then medians of the previous 3
    np.testing.assert_array_equal(count, [0, 1, 2, 3, 3, 3])
    np.testing.assert_allclose(med, [np.nan, np.nan, 1.5, 2.0, 3.0, 4.0], equal_nan=True)


def test_inconclusive_values_are_skipped_as_history():
    v = np.array([1.0, np.nan, 2.0, np.nan, 3.0, 100.0])
    med, count = trailing_median(v, trailing=3, min_history=3)
    assert count[5] == 3 and med[5] == 2.0  # the previous three finite values 1, 2, 3
    assert np.isnan(med[:5]).all()


def test_drift_flags_exactly_the_jump():
    values = np.array([0.80, 0.84, 0.78, 0.82, 0.79, 1.50]) * 1e-3
    flags, med, rel = drift(values, DriftRule(fraction=0.25, trailing=5, min_history=3), floor=1e-4)
    assert flags.tolist() == [False, False, False, False, False, True]
    assert med[5] == pytest.approx(0.80e-3, abs=1e-12)  # median of the five before
    assert rel[5] == pytest.approx(0.70 / 0.80, rel=1e-9)


def test_steady_series_is_never_flagged():
    rng = np.random.default_rng(1)
    values = 1e-3 * (1 + 0.05 * rng.uniform(-1, 1, 200))  # +-5 % noise, limit 25 %
    flags, _, _ = drift(values, DriftRule(), floor=1e-4)
    assert not flags.any()


def test_floor_keeps_a_near_zero_median_from_flagging_noise():
    values = np.array([0.1, -0.2, 0.15, 0.05, 0.3])  # SNR change in %, around 0
    flags, _, _ = drift(values, DriftRule(fraction=0.25, trailing=4, min_history=3), floor=1.0)
    assert not flags.any()  # 0.2 % off a 0.1 % median is 20 % of the 1 % floor: below 25 %
    flags, _, _ = drift(np.append(values[:4], 2.0), DriftRule(fraction=0.25, trailing=4, min_history=3), floor=1.0)
    assert flags.tolist() == [False, False, False, False, True]


@pytest.mark.parametrize("kw, name", [({"fraction": 0}, "fraction"), ({"fraction": float("nan")}, "fraction"),
                                      ({"trailing": 0}, "trailing"), ({"min_history": 6}, "min_history")])
def test_bad_rule_names_the_parameter(kw, name):
    with pytest.raises(ValueError, match=name):
        DriftRule(**kw)


def test_bad_input_is_a_clear_error():
    with pytest.raises(ValueError, match="1-D"):
        trailing_median(np.zeros((2, 2)), 3, 1)
    with pytest.raises(ValueError, match="floor"):
        drift(np.zeros(3), DriftRule(), floor=0.0)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.one_of(st.floats(-1e6, 1e6), st.just(float("nan"))), min_size=0, max_size=40),
       st.integers(1, 7), st.integers(1, 7))
def test_matches_a_naive_loop(values, trailing, min_history):
    min_history = min(min_history, trailing)
    v = np.array(values, dtype=float)
    med, count = trailing_median(v, trailing, min_history)
    for i in range(v.size):
        prior = [x for x in v[:i] if np.isfinite(x)][-trailing:]
        assert count[i] == len(prior)
        if len(prior) >= min_history:
            assert med[i] == pytest.approx(float(np.median(prior)), rel=1e-12, abs=1e-12)
        else:
            assert np.isnan(med[i])


# -- "regression" = passed before on the rig, fails now ----------------------------------
def _build(rows, first_passes=None):
    from mrlab.report.build import build_report
    from mrlab.validate import load_spec

    return build_report(date="2026-12-09", created_at="2026-12-09T03:00:00+00:00", spec=load_spec("v1"),
                        spec_digest="d", since=None, previous_date=None, previous_failing=[], pages=[rows],
                        history=[], errors={}, validated=set(), first_passes=first_passes)


def _rows(run_id, rig, start_ns, status, check="scan.protocol.tr_s.baseline"):
    from mrlab.store.catalog.nightly import RunRows

    return RunRows(run_id, rig, "mr_scan", start_ns, status, {"pass": int(status == "pass"), "fail": int(status == "fail"),
                                                              "inconclusive": 0},
                   [(check, status, 1.0, 0.5, "s", None if status == "pass" else "TR 1 s, required 0.5 s")])


def test_a_failure_without_an_earlier_pass_is_listed_apart():
    calls = []

    def never_passed(pairs):
        calls.append(set(pairs))
        return {}

    r = _build([_rows("run_a", "scanner-1", 100, "fail")], never_passed)
    assert r.regressions == [] and not r.regression
    assert [(g.run_id, g.kind) for g in r.failing_without_history] == [("run_a", "no_history")]
    assert calls == [{("scanner-1", "scan.protocol.tr_s.baseline")}]


def test_a_failure_after_a_pass_is_a_regression():
    history = {("scanner-1", "scan.protocol.tr_s.baseline"): (50, "run_ok")}
    r = _build([_rows("run_b", "scanner-1", 100, "fail"), _rows("run_c", "scanner-2", 100, "fail")],
               lambda pairs: {p: history[p] for p in pairs if p in history})
    assert [(g.run_id, g.kind) for g in r.regressions] == [("run_b", "out_of_spec")]
    assert "passed before: run_ok" in r.regressions[0].reason
    assert [g.run_id for g in r.failing_without_history] == ["run_c"]  # the other scanner never passed
    # a pass that came after the failure is no history for it
    later = {("scanner-1", "scan.protocol.tr_s.baseline"): (200, "run_later")}
    r = _build([_rows("run_b", "scanner-1", 100, "fail")], lambda pairs: {p: later[p] for p in pairs if p in later})
    assert r.regressions == [] and [g.run_id for g in r.failing_without_history] == ["run_b"]


def test_not_applicable_verdicts_are_counted_and_never_regress():
    from mrlab.store.catalog.nightly import RunRows

    rows = RunRows("run_n", "scanner-1", "mr_scan", 100, "pass", {"pass": 1, "fail": 0, "inconclusive": 0},
                   [("scan.protocol.tr_s.baseline", "not_applicable", 1.0, 0.5, "s", "another protocol than M1"),
                    ("scan.protocol.sequence.baseline", "pass", None, None, "1", None)])
    r = _build([rows], lambda pairs: {})
    assert r.verdict_counts["not_applicable"] == 1 and r.regressions == [] and r.failing_without_history == []
    assert r.runs[0].cells["scan.protocol.tr_s.baseline"] == "not_applicable"
