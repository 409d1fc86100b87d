"""Verdict semantics: not_applicable (signals absent, named) never counts against a run;
inconclusive is for data present that cannot decide; a run passes when every applicable
check passed and its kind's own checks applied."""

import numpy as np
import pytest
import vruns as runs

from mrlab.signals import RunSignals
from mrlab.validate import ValidationResult, Verdict, validate_run
from mrlab.validate.verdict import overall_status


def _v(cid, status):
    return Verdict(cid, (), status, reason="" if status == "pass" else "why")


def test_not_applicable_needs_a_reason_and_rolls_up_as_nothing():
    with pytest.raises(ValueError, match="needs a reason"):
        Verdict("x.y", (), "not_applicable")
    p, na = _v("a.b", "pass"), _v("kinematics.theta_residual", "not_applicable")
    assert ValidationResult("free", False, "", "v1", [p, na]).status == "pass"
    assert ValidationResult("free", False, "", "v1", [p, na, _v("a.c", "inconclusive")]).status == "inconclusive"
    assert ValidationResult("free", False, "", "v1", [na, _v("a.c", "fail")]).status == "fail"
    counts = ValidationResult("free", False, "", "v1", [p, na]).counts()
    assert counts == {"pass": 1, "fail": 0, "inconclusive": 0, "not_applicable": 1}


def test_nothing_applicable_is_inconclusive_not_pass():
    st, why = overall_status([_v("kinematics.theta_residual", "not_applicable")])
    assert st == "inconclusive" and "no check applied" in why
    assert overall_status([])[0] == "inconclusive"


def test_own_checks_must_apply_for_a_pass():
    vs = [_v("integrity.jitter@/x", "pass"), _v("virtual_fixture.switch_latency", "not_applicable")]
    st, why = overall_status(vs, ("virtual_fixture",))
    assert st == "inconclusive" and "virtual_fixture" in why
    vs.append(_v("virtual_fixture.fault_threshold", "pass"))
    assert overall_status(vs, ("virtual_fixture",))[0] == "pass"


def test_staircase_without_imu_passes_with_kinematics_not_applicable(spec):
    """Issue 13 #6: every-kind checks whose signals are absent no longer block a pass."""
    res = validate_run(runs.staircase_run(dead_zone_m=1.5e-3), spec)
    kin = [v for v in res.verdicts if v.check_id.startswith("kinematics.")]
    assert kin and all(v.status == "not_applicable" for v in kin)
    assert all("imu_theta" in v.reason for v in kin)
    own = [v for v in res.verdicts if v.check_id.startswith("motion_transmission.")]
    assert own and all(v.status == "pass" for v in own), [(v.check_id, v.reason) for v in own if v.status != "pass"]
    bad = [(v.check_id, v.status, v.reason) for v in res.verdicts if v.status not in ("pass", "not_applicable")]
    assert not bad
    assert res.status == "pass", res.status_reason
    assert res.to_dict()["status_reason"].startswith("all ")


def test_missing_kind_signals_are_named_and_the_run_is_not_passed(spec):
    t = np.arange(0, 30, 1e-3)
    run = RunSignals.from_flat(t, {"line1": np.zeros_like(t) + 100.0 * np.sin(t)}, metadata={"kind": "staircase"})
    res = validate_run(run, spec)
    mt = [v for v in res.verdicts if v.check_id.startswith("motion_transmission.")]
    assert mt and all(v.status == "not_applicable" for v in mt)
    assert all("master_q1 or master_q2" in v.reason for v in mt)
    assert res.status == "inconclusive" and "motion_transmission" in res.status_reason


def test_data_present_but_undecidable_stays_inconclusive(spec):
    t = np.arange(0, 0.002, 1e-3)  # two samples: signals present, no analysis can run
    run = RunSignals.from_flat(t, {"master_q1": t, "slave_q1": t}, metadata={"kind": "chirp"})
    fr = [v for v in validate_run(run, spec).verdicts if v.check_id.startswith("frequency_response.")]
    assert fr and all(v.status == "inconclusive" for v in fr)


def test_single_stream_clock_offset_is_not_applicable(spec):
    t = np.arange(0, 10, 1e-3)
    run = RunSignals.from_flat(t, {"master_q1": 0.001 * np.sin(t)}, metadata={"kind": "free"})
    v = validate_run(run, spec).by_id()["integrity.clock_offset"]
    assert v.status == "not_applicable" and "fewer than two" in v.reason
