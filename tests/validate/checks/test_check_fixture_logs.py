"""C2 from what a rig logs: line pressure and the fault flag are enough; the pressure
loop column refines it. Known truth: a ramp crossing sigma at a known time, noise of a
known sd, a fault raised a known latency after the true crossing (issue 13's case:
0.4 psi/s, 0.03 psi noise, crossing at 5.000 s)."""

import numpy as np
import pytest
from vruns import verdicts_of

from mrlab.signals import RunSignals, TopicFrame
from mrlab.units import PSI_PA
from mrlab.validate import validate_run
from mrlab.validate.analysis.crossing import first_crossing


def fixture_log(*, ramp_psi_s=0.4, noise_psi=0.03, t_cross=5.0, fault_latency_s=0.010, switch_after_s=0.005,
                rate_hz=1000.0, with_loop=False, raise_fault=True, regulate=True, seed=0, dur_s=12.0) -> RunSignals:
    """|P| = 3 psi + ramp (t - t_cross) + noise until the fault; then (the servos
    switching `switch_after_s` later) decays to 0 gauge; human master sine, motor mirrors."""
    t = np.arange(0, dur_s, 1 / rate_hz)
    rng = np.random.default_rng(seed)
    ramp = 3.0 + ramp_psi_s * (t - t_cross)
    t_fault = t_cross + fault_latency_s
    t_sw = t_fault + switch_after_s
    p = ramp.copy()
    if raise_fault and regulate:
        p = np.where(t < t_sw, ramp, (3.0 + ramp_psi_s * (t_sw - t_cross)) * np.exp(-(t - t_sw) / 0.1))
    p = (p + rng.normal(0, noise_psi, t.size)) * PSI_PA
    human = 0.005 * np.sin(2 * np.pi * 0.5 * t)
    motor = np.where(t >= t_sw, -(human - np.interp(t_sw, t, human)), 0.0) if raise_fault else np.zeros_like(t)
    cols = {"line1": p, "master_q1": human, "motor_q1": motor}
    run = RunSignals.from_flat(t, cols, metadata={"kind": "virtual_fixture"})
    # the controller state logged on change, as rigs do: 0 at start, then the fault
    st_t = [0.0] + ([t_fault] if raise_fault else [])
    st = {"fault": np.array([0] + ([1] if raise_fault else []), dtype=np.float64)}
    if with_loop:
        st_t = [0.0] + ([t_fault, t_sw] if raise_fault else [])
        st = {"fault": np.array([0] + ([1, 1] if raise_fault else []), dtype=np.float64),
              "pressure_loop": np.array([0] + ([0, 7] if raise_fault else []), dtype=np.float64)}
    run.topics["/controller/state"] = TopicFrame(np.round(np.array(st_t) * 1e9).astype(np.int64) + run.t0_ns, st)
    return run


def test_issue_example_fault_flag_alone_is_enough(spec2):
    g = verdicts_of(validate_run(fixture_log(), spec2), "virtual_fixture")
    lat = g["fault_latency"]
    assert lat.status == "pass" and lat.value == pytest.approx(0.010, abs=0.005)
    assert lat.details["t_cross_s"] == pytest.approx(5.0, abs=0.005)
    assert g["fault_threshold"].status == "pass"
    assert g["fault_threshold"].value == pytest.approx(3.004 * PSI_PA, abs=0.01 * PSI_PA)
    assert g["switch_latency"].status == "not_applicable" and "ctrl_pressure_loop" in g["switch_latency"].reason
    assert g["pressure_regulated"].status == "pass" and g["motor_mirrors_human"].status == "pass"
    assert g["pressure_regulated"].details["regulated_window_from"] == "ctrl_fault"


def test_pressure_loop_column_refines(spec2):
    g = verdicts_of(validate_run(fixture_log(with_loop=True), spec2), "virtual_fixture")
    assert g["switch_latency"].status == "pass"
    assert g["switch_latency"].value == pytest.approx(0.015, abs=0.005)
    assert g["pressure_regulated"].details["regulated_window_from"] == "ctrl_pressure_loop"


@pytest.mark.parametrize("latency", [0.0, 0.010, 0.040])
def test_latency_accuracy_over_seeds(spec2, latency):
    """12 noise draws per latency. The crossing is fitted on the ramp before the fault only
    (after it the loop may pull |P| down), 5 s of it: se ~2.1 ms at the issue's noise, the
    bound of any unbiased estimator on those samples. Measured: rms error ~2 ms, |error|
    <= 5 ms in >= 11 of 12, every error within 3.5 x its own stated se."""
    errs, ses = [], []
    for seed in range(12):
        g = verdicts_of(validate_run(fixture_log(fault_latency_s=latency, seed=seed), spec2), "virtual_fixture")
        lat = g["fault_latency"]
        assert lat.status == "pass", lat.reason
        errs.append(lat.value - latency)
        ses.append(lat.details["t_cross_se_s"])
    errs, ses = np.array(errs), np.array(ses)
    assert np.sqrt(np.mean(errs**2)) < 0.003
    assert np.mean(np.abs(errs) <= 0.005) >= 11 / 12
    assert np.all(np.abs(errs) <= 3.5 * ses)
    assert abs(np.mean(errs)) < 0.002  # unbiased (the first-noisy-sample rule was 0.2 s early)


def test_slow_fault_fails(spec2):
    g = verdicts_of(validate_run(fixture_log(fault_latency_s=0.3), spec2), "virtual_fixture")
    assert g["fault_latency"].status == "fail" and g["fault_latency"].value == pytest.approx(0.3, abs=0.005)


def test_no_fault_raised_fails_without_a_loop_column(spec2):
    g = verdicts_of(validate_run(fixture_log(raise_fault=False), spec2), "virtual_fixture")
    assert g["fault_threshold"].status == "fail" and "no over-pressure fault" in g["fault_threshold"].reason
    assert g["fault_latency"].status == "fail"
    assert g["fault_threshold"].details["t_cross_s"] == pytest.approx(5.0, abs=0.005)


def test_too_noisy_to_time_is_inconclusive_not_pass(spec2):
    """0.3 psi of noise on a 0.4 psi/s ramp: the crossing is known to ~+-20 ms only."""
    g = verdicts_of(validate_run(fixture_log(noise_psi=0.3), spec2), "virtual_fixture")
    assert g["fault_latency"].status == "inconclusive" and "known only to" in g["fault_latency"].reason


def test_first_noisy_sample_is_not_the_crossing():
    t = np.arange(0, 8, 1e-3)
    x = 3.0 + 0.4 * (t - 5.0) + np.random.default_rng(1).normal(0, 0.03, t.size)
    naive = t[np.argmax(x > 3.0)]
    c = first_crossing(t, x, 3.0, fit_s=5.0)
    assert naive < 4.9  # the issue's 4.804 s
    assert c is not None and c.method == "line fit" and c.t_s == pytest.approx(5.0, abs=0.003)
    assert c.se_s < 0.002


def test_no_crossing_and_a_fault_below_sigma():
    t = np.arange(0, 8, 1e-3)
    x = np.minimum(2.0, 0.4 * t) + np.random.default_rng(2).normal(0, 0.03, t.size)
    assert first_crossing(t, x, 3.0) is None
    assert first_crossing(t, x, 3.0, end_s=6.0) is None  # a fault at 2 psi is no crossing
