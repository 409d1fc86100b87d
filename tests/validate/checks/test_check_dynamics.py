"""Dynamic tracking (A5) and frequency response (A6) on runs through known dynamics."""

import numpy as np
import pytest
import vruns as runs
from vruns import verdicts_of

from mrlab.validate import validate_run


def test_trapezoid_lag_and_errors(spec):
    g = verdicts_of(validate_run(runs.trapezoid_run(pole_hz=5.0, delay_s=0.1), spec), "dynamic_tracking")
    # a ramp through delay + first-order lags by delay + 1/(2 pi pole): 0.132 s, within 10 ms
    assert g["lag"].value == pytest.approx(0.1 + 1 / (2 * np.pi * 5.0), abs=0.010)
    assert g["lag"].status == "pass"
    # ramp speed 24 mm/s x 0.132 s = 3.2 mm peak error, within 0.3 mm (the pole's transient)
    assert g["peak_error"].value == pytest.approx(0.024 * 0.132, abs=0.3e-3)
    assert g["rms_error"].status == "pass" and g["peak_error"].status == "pass"
    assert g["rms_error"].details["rms_error_lag_compensated_m"] < g["rms_error"].value


def test_slow_line_fails_lag(spec):
    g = verdicts_of(validate_run(runs.trapezoid_run(pole_hz=0.5, delay_s=0.2), spec), "dynamic_tracking")
    assert g["lag"].value == pytest.approx(0.2 + 1 / (2 * np.pi * 0.5), abs=0.03)  # ramps 1.25 s: lag not fully settled
    assert g["lag"].status == "fail"
    assert g["peak_error"].status == "fail"  # 24 mm/s x 0.52 s = 12 mm > 10.5 mm


def test_still_master_is_inconclusive(spec):
    run = runs.trapezoid_run()
    run.topics["/master/human/actuators"].columns["q1_m"][:] = 0.0
    g = verdicts_of(validate_run(run, spec), "dynamic_tracking")
    assert all(v.status == "inconclusive" and "nothing to track" in v.reason for v in g.values())


def test_chirp_bandwidth_and_delay_recovered(spec):
    g = verdicts_of(validate_run(runs.chirp_run(pole_hz=1.0, delay_s=0.1), spec), "frequency_response")
    assert g["bandwidth"].value == pytest.approx(1.0, rel=0.10)  # the 10 %
    assert g["delay"].value == pytest.approx(0.1, abs=0.010)  # the 10 ms
    assert {v.status for v in g.values()} == {"pass"}
    assert g["coherence"].value > 0.95


def test_slow_chirp_fails(spec):
    g = verdicts_of(validate_run(runs.chirp_run(pole_hz=0.6, delay_s=0.2), spec), "frequency_response")
    assert g["bandwidth"].value == pytest.approx(0.6, rel=0.10)
    assert g["delay"].value == pytest.approx(0.2, abs=0.010)
    assert g["bandwidth"].status == "fail" and g["delay"].status == "fail"


def test_low_coherence_chirp_is_inconclusive(spec):
    g = verdicts_of(validate_run(runs.chirp_run(output_noise_only=True), spec), "frequency_response")
    assert g["coherence"].status == "fail"
    for n in ("bandwidth", "delay"):
        assert g[n].status == "inconclusive" and "coherence" in g[n].reason


def test_short_chirp_is_inconclusive(spec):
    g = verdicts_of(validate_run(runs.chirp_run(dur_s=30.0), spec), "frequency_response")
    assert all(v.status == "inconclusive" and "Welch" in v.reason for v in g.values())
