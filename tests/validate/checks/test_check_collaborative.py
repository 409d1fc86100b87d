"""Collaborative modes: assisted penetration (C1) and the virtual fixture (C2)."""

import numpy as np
import pytest

import vruns as runs
from vruns import verdicts_of
from mrlab.units import PSI_PA
from mrlab.validate import validate_run


@pytest.fixture(scope="module")
def baseline():
    return runs.penetration_run(peak_n=1.97)


def test_penetration_reductions_against_baseline(spec, baseline):
    assisted = runs.penetration_run(peak_n=1.2, assist_hz=20.0, assist_amp_n=0.1)
    g = verdicts_of(validate_run(assisted, spec, baseline=baseline), "penetration")
    # linear rise from contact to the peak: means scale with the peak -> 1 - 1.2/1.97
    expect = 1 - 1.2 / 1.97
    for n in ("mean_force_reduction", "mean_pressure_reduction", "deflection_reduction"):
        assert g[n].value == pytest.approx(expect, abs=0.03)  # contact detection +- a few ms of ramp
        assert g[n].status == "pass"
    assert g["peak_force_reduction"].value == pytest.approx(1 - 1.3 / 1.97, abs=0.03)  # peak + ripple
    assert g["mean_force_reduction"].details["baseline_peak_force_n"] == pytest.approx(1.97, abs=0.01)
    assert g["mean_force_reduction"].details["motor_oscillation_hz"] == pytest.approx(20.0, abs=1.5)
    assert g["mean_force_reduction"].window_end_s == pytest.approx(2.0, abs=0.01)  # the puncture


def test_penetration_worse_than_baseline_fails(spec, baseline):
    g = verdicts_of(validate_run(runs.penetration_run(peak_n=2.2, assist_hz=20.0), spec, baseline=baseline),
                    "penetration")
    assert g["mean_force_reduction"].status == "fail" and g["peak_force_reduction"].status == "fail"


def test_penetration_without_baseline_is_inconclusive(spec):
    g = verdicts_of(validate_run(runs.penetration_run(assist_hz=20.0), spec), "penetration")
    assert all(v.status == "inconclusive" and "baseline" in v.reason for v in g.values())
    assert g["mean_force_reduction"].details["peak_force_n"] == pytest.approx(1.97, abs=0.01)


def test_penetration_at_low_assist_frequency_is_inconclusive(spec, baseline):
    g = verdicts_of(validate_run(runs.penetration_run(peak_n=1.2, assist_hz=5.0), spec, baseline=baseline),
                    "penetration")
    assert all(v.status == "inconclusive" and "20 Hz" in v.reason for v in g.values())


def test_fixture_good(spec):
    g = verdicts_of(validate_run(runs.fixture_run(latency_s=0.01), spec), "virtual_fixture")
    assert g["switch_latency"].value == pytest.approx(0.01, abs=0.002)  # 2 samples: crossing noise
    assert g["fault_threshold"].value == pytest.approx(3.0 * PSI_PA, abs=0.1 * PSI_PA)
    assert g["motor_mirrors_human"].value == pytest.approx(-1.0, abs=1e-6)
    assert {v.status for v in g.values()} == {"pass"}


def test_fixture_failures(spec):
    early = verdicts_of(validate_run(runs.fixture_run(fault_at_psi=2.0), spec), "virtual_fixture")
    assert early["fault_threshold"].status == "fail"  # raised at 2 psi, below sigma
    slow = verdicts_of(validate_run(runs.fixture_run(latency_s=0.3), spec), "virtual_fixture")
    assert slow["switch_latency"].status == "fail"
    unreg = verdicts_of(validate_run(runs.fixture_run(regulate=False), spec), "virtual_fixture")
    assert unreg["pressure_regulated"].status == "fail"
    follow = verdicts_of(validate_run(runs.fixture_run(mirror=False), spec), "virtual_fixture")
    assert follow["motor_mirrors_human"].status == "fail"
    none = verdicts_of(validate_run(runs.fixture_run(raise_fault=False), spec), "virtual_fixture")
    assert none["fault_threshold"].status == "fail" and "no over-pressure fault" in none["fault_threshold"].reason
    assert none["switch_latency"].status == "inconclusive"


def test_fixture_not_exercised_is_inconclusive(spec):
    run = runs.fixture_run()
    p = run.topics["/lines/pressure"].columns["line1_pa"]
    p[:] = np.clip(p, None, 1.0 * PSI_PA)
    run.topics["/controller/state"].columns["fault"][:] = 0
    g = verdicts_of(validate_run(run, spec), "virtual_fixture")
    assert all(v.status == "inconclusive" and "never exceeded sigma" in v.reason for v in g.values())
