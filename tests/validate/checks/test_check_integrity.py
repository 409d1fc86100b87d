"""Data integrity: rate, jitter, gaps, monotonic clocks, NaN, saturation, clock offset."""

import numpy as np
import pytest
from vruns import verdicts_of

from mrlab.signals import RunSignals, TopicFrame
from mrlab.units import PSI_PA
from mrlab.validate import validate_run


def _run(n=5000, rate=1000.0, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate
    return RunSignals.from_flat(t, {
        "slave_q1": 0.01 * np.sin(t) + rng.normal(0, 1e-5, n),
        "line1": PSI_PA * (np.sin(2 * t) + rng.normal(0, 0.01, n)),
    }, metadata={"kind": "free"})


def test_clean_run_passes(spec):
    g = verdicts_of(validate_run(_run(), spec), "integrity")
    assert g["sample_rate@/slave/actuators"].value == pytest.approx(1000.0)
    assert all(v.status == "pass" for v in g.values()), [v for v in g.values() if v.status != "pass"]
    assert g["clock_offset"].value == 0.0


def test_gap_nan_and_saturation_fail(spec):
    run = _run()
    fr = run.topics["/lines/pressure"]
    keep = np.r_[0:2000, 2200:5000]  # a 0.2 s hole
    p = np.clip(fr.columns["line1_pa"][keep], None, 0.8 * PSI_PA)  # sensor flat-tops at 0.8 psi
    p[10:15] = np.nan
    run.topics["/lines/pressure"] = TopicFrame(fr.t_ns[keep], {"line1_pa": p})
    g = verdicts_of(validate_run(run, spec), "integrity")
    gap = g["max_gap@/lines/pressure"]
    assert gap.status == "fail" and gap.value == pytest.approx(0.201, abs=1e-6)
    assert gap.window_start_s == pytest.approx(1.999) and gap.window_end_s == pytest.approx(2.2)
    assert g["nonfinite@/lines/pressure"].value == pytest.approx(5 / keep.size)
    sat = g["saturation@/lines/pressure"]
    assert sat.status == "fail" and sat.details["level"] == pytest.approx(0.8 * PSI_PA)
    assert g["max_gap@/slave/actuators"].status == "pass"
    # the pressure stream ends with the others but its hole does not move its start/end
    assert g["clock_offset"].status == "pass"


def test_backwards_clock_and_offset_streams(spec):
    run = _run()
    fr = run.topics["/slave/actuators"]
    t_ns = fr.t_ns.copy()
    t_ns[100] = t_ns[98]  # a timestamp going back
    run.topics["/slave/actuators"] = TopicFrame(t_ns, fr.columns)
    late = run.topics["/lines/pressure"]
    run.topics["/lines/pressure"] = TopicFrame(late.t_ns + 300_000_000, late.columns)  # 0.3 s later
    run.topics["/needle/imu"] = TopicFrame(fr.t_ns[::10], {"theta_rad": np.zeros(500)})
    g = verdicts_of(validate_run(run, spec), "integrity")
    mono = g["monotonic@/slave/actuators"]
    assert mono.status == "fail" and mono.value == 1.0
    off = g["clock_offset"]
    assert off.status == "fail" and off.value == pytest.approx(0.3, abs=1e-6)
    assert off.details["worst_topic"] == "/lines/pressure"
    assert g["sample_rate@/needle/imu"].value == pytest.approx(100.0)


def test_slow_stream_fails_sample_rate(spec):
    g = verdicts_of(validate_run(_run(n=500, rate=50.0), spec), "integrity")
    assert g["sample_rate@/slave/actuators"].status == "fail"
    assert "below the limit" in g["sample_rate@/slave/actuators"].reason


def test_jittery_clock_fails(spec):
    run = _run()
    fr = run.topics["/slave/actuators"]
    rng = np.random.default_rng(2)
    t_ns = fr.t_ns + rng.integers(-300_000, 300_000, fr.t_ns.size)  # +-0.3 ms on 1 ms
    run.topics["/slave/actuators"] = TopicFrame(np.sort(t_ns), fr.columns)
    g = verdicts_of(validate_run(run, spec), "integrity")
    assert g["jitter@/slave/actuators"].status == "fail"
    assert g["jitter@/lines/pressure"].status == "pass"
