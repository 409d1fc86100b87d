"""Verdict serialisation (against the mrlab.Verdict schema), kind resolution and
recognition, and the engine's handling of checks that cannot run."""

import json
import math

import numpy as np
import pytest
import vruns as runs
from hypothesis import given
from hypothesis import strategies as st

from mrlab.schemas import registry
from mrlab.signals import RunSignals
from mrlab.validate import ValidationResult, Verdict, detect_kind, validate_run


def test_verdict_fields_match_the_protobuf_schema():
    v = Verdict("limits.stroke", ("G2",), "fail", 0.06, 0.054, "m", -0.006, 1.0, 2.0, "too far", "v1", {"a": np.float64(1)})
    cls = registry().message_class("mrlab.Verdict")
    msg = cls(**v.message_fields())
    assert set(v.message_fields()) == {f.name for f in cls.DESCRIPTOR.fields}
    back = cls.FromString(msg.SerializeToString())
    assert back.check_id == "limits.stroke" and list(back.spec_ids) == ["G2"] and back.margin == pytest.approx(-0.006)


@given(value=st.one_of(st.floats(allow_nan=True, allow_infinity=False), st.just(float("nan"))))
def test_to_dict_is_json(value):
    v = Verdict("x.y", (), "inconclusive", value, reason="because", details={"arr": np.arange(3), "nan": float("nan")})
    d = json.loads(json.dumps(v.to_dict(), allow_nan=False))
    assert d["details"]["arr"] == [0, 1, 2] and d["details"]["nan"] is None
    assert (d["value"] is None) == math.isnan(value)


def test_verdict_requires_reason_and_known_status():
    with pytest.raises(ValueError, match="needs a reason"):
        Verdict("x.y", (), "fail")
    with pytest.raises(ValueError, match="status"):
        Verdict("x.y", (), "maybe", reason="r")


def test_result_status_rolls_up():
    p = Verdict("a.b", (), "pass")
    i = Verdict("a.c", (), "inconclusive", reason="r")
    f = Verdict("a.d", (), "fail", reason="r")
    assert ValidationResult("free", False, "", "v1", [p]).status == "pass"
    assert ValidationResult("free", False, "", "v1", [p, i]).status == "inconclusive"
    assert ValidationResult("free", False, "", "v1", [p, i, f]).status == "fail"
    assert ValidationResult("free", False, "", "v1", [p, f]).counts() == {"pass": 1, "fail": 1, "inconclusive": 0,
                                                                          "not_applicable": 0}


@pytest.mark.parametrize(
    "build, kind",
    [
        (lambda: runs.staircase_run(kind=None), "staircase"),
        (lambda: runs.trapezoid_run(kind=None), "trapezoid"),
        (lambda: runs.chirp_run(kind=None), "chirp"),
        (lambda: runs.insertion_steps_run(kind=None), "insertion_steps"),
        (lambda: runs.insertion_force_run(kind=None), "insertion_force"),
        (lambda: runs.penetration_run(kind=None), "penetration"),
        (lambda: runs.fixture_run(kind=None), "virtual_fixture"),
        (lambda: runs.angle_comp_run(kind=None), "angle_compensation"),
    ],
)
def test_kind_recognised_from_signals(spec, build, kind):
    run = build()
    found, why = detect_kind(run)
    assert found == kind, why
    res = validate_run(run, spec)
    assert res.kind == kind and res.kind_detected
    assert "recognised from the signals" in res.detection_reason


def test_unrecognisable_run_is_free(spec):
    t = np.arange(0, 20, 1e-3)
    run = RunSignals.from_flat(t, {"master_q1": 0.01 * np.random.default_rng(0).normal(size=t.size)})
    res = validate_run(run, spec)
    assert res.kind == "free" and res.kind_detected
    assert {v.check_id.split(".")[0] for v in res.verdicts} <= {"kinematics", "limits", "integrity"}


def test_kind_from_metadata_and_argument(spec):
    run = runs.staircase_run(kind="staircase")
    res = validate_run(run, spec)
    assert res.kind == "staircase" and not res.kind_detected and res.detection_reason == "run metadata 'kind'"
    res2 = validate_run(run, spec, kind="trapezoid")
    assert res2.kind == "trapezoid" and any(v.check_id.startswith("dynamic_tracking.") for v in res2.verdicts)
    assert not any(v.check_id.startswith("motion_transmission.") for v in res2.verdicts)
    with pytest.raises(ValueError, match="kind"):
        validate_run(run, spec, kind="tango")


def test_unknown_metadata_kind_is_recognised_and_said(spec):
    run = runs.staircase_run(kind="stairs")
    res = validate_run(run, spec)
    assert res.kind == "staircase" and res.kind_detected and "'stairs' is unknown" in res.detection_reason


def test_every_verdict_carries_spec_version_and_evidence(spec):
    res = validate_run(runs.staircase_run(), spec)
    assert res.verdicts
    for v in res.verdicts:
        assert v.spec_version == "v1"
        assert v.status in ("pass", "fail", "inconclusive", "not_applicable")
        if v.status in ("pass", "fail"):
            assert math.isfinite(v.value) and math.isfinite(v.threshold) and math.isfinite(v.margin)
            assert v.window_start_s <= v.window_end_s
        else:
            assert v.reason


def test_analysis_error_becomes_inconclusive(spec):
    t = np.arange(0, 0.002, 1e-3)  # two samples: no analysis can run
    run = RunSignals.from_flat(t, {"master_q1": t, "slave_q1": t}, metadata={"kind": "chirp"})
    res = validate_run(run, spec)
    fr = [v for v in res.verdicts if v.check_id.startswith("frequency_response.")]
    assert fr and all(v.status == "inconclusive" for v in fr)


def test_rejects_non_runsignals(spec):
    with pytest.raises(TypeError, match="RunSignals"):
        validate_run({"a": 1}, spec)


def test_slow_chirp_is_not_a_trapezoid(spec):
    """A linear chirp starting at 0.05 Hz dwells at its crests like a trapezoid's flats;
    the flats' varying lengths and the sweeping zero-crossing rate tell them apart."""
    t = np.arange(0, 300, 1e-2)
    from scipy import signal as sps

    x = 0.01 * sps.chirp(t, f0=0.05, t1=t[-1], f1=1.5)
    run = RunSignals.from_flat(t, {"master_q1": x, "slave_q1": x})
    assert detect_kind(run)[0] == "chirp"


def test_nan_in_signals_makes_the_check_inconclusive_not_wrong(spec):
    run = runs.trapezoid_run()
    run.topics["/slave/actuators"].columns["q1_m"][1000:1010] = np.nan
    res = validate_run(run, spec)
    g = {v.check_id: v for v in res.verdicts}
    assert g["dynamic_tracking.lag"].status == "inconclusive" and "non-finite" in g["dynamic_tracking.lag"].reason
    assert g["integrity.nonfinite@/slave/actuators"].status == "fail"
