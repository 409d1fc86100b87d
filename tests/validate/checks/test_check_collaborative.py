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
    # the ramp (1 psi/s from t = 1 s) truly crosses 3 psi at 4.000 s; this synthetic rig
    # raises its fault on the first noisy sample above 3 psi (t_fault_s), 28 ms early: a
    # reaction cannot precede its crossing, so the crossing is taken at the fault (clamped)
    # and the switch latency counts from there, never negative
    t_fault = g["switch_latency"].details["t_fault_s"]
    truth = t_fault + 0.01 - min(4.0, t_fault)
    assert g["switch_latency"].value == pytest.approx(truth, abs=0.003) and g["switch_latency"].value >= 0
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
    none = verdicts_of(validate_run(runs.fixture_run(raise_fault=False, regulate=False), spec), "virtual_fixture")
    assert none["fault_threshold"].status == "fail" and "no over-pressure fault" in none["fault_threshold"].reason
    assert none["switch_latency"].status == "fail" and "no servo switched" in none["switch_latency"].reason


def test_fixture_not_exercised_is_inconclusive(spec):
    run = runs.fixture_run()
    p = run.topics["/lines/pressure"].columns["line1_pa"]
    p[:] = np.clip(p, None, 1.0 * PSI_PA)
    run.topics["/controller/state"].columns["fault"][:] = 0
    run.topics["/controller/state"].columns["pressure_loop"][:] = 0
    g = verdicts_of(validate_run(run, spec), "virtual_fixture")
    assert all(v.status == "inconclusive" and "not exercised" in v.reason for v in g.values())


def test_penetration_judged_against_the_runs_own_unassisted_trial(spec):
    """C1's protocol toggles the motor master between modes in one run: the 20 Hz trial is
    judged against the unassisted one, even though that one holds the run's largest
    puncture (which alone used to decide: 'motor master does not oscillate')."""
    run = runs.penetration_trials_run([(1.97, 0.0), (1.2, 20.0)])
    g = verdicts_of(validate_run(run, spec), "penetration")
    expect = 1 - 1.2 / 1.97
    for n in ("mean_force_reduction", "mean_pressure_reduction", "deflection_reduction", "peak_force_reduction"):
        assert g[n].status == "pass" and g[n].value == pytest.approx(expect, abs=0.03), n
    d = g["mean_force_reduction"].details
    assert d["baseline_source"] == "unassisted trials of this run" and d["assisted_trials"] == 1
    assert [round(tr["assist_hz"]) for tr in d["trials"]] == [0, 20]
    assert g["mean_force_reduction"].window_start_s > 4.0  # the assisted trial's window


def test_penetration_other_modes_reported_not_judged(spec):
    run = runs.penetration_trials_run([(1.97, 0.0), (1.8, 5.0), (1.5, 10.0), (1.2, 20.0), (1.3, 20.0)])
    g = verdicts_of(validate_run(run, spec), "penetration")
    d = g["mean_force_reduction"].details
    assert [round(tr["assist_hz"]) for tr in d["trials"]] == [0, 5, 10, 20, 20]
    assert d["assisted_trials"] == 2  # the 20 Hz trials, averaged
    assert g["mean_force_reduction"].value == pytest.approx(1 - 1.25 / 1.97, abs=0.03)
    only_slow = runs.penetration_trials_run([(1.97, 0.0), (1.8, 5.0)])
    g = verdicts_of(validate_run(only_slow, spec), "penetration")
    assert all(v.status == "inconclusive" and "5 Hz" in v.reason and "20 Hz" in v.reason for v in g.values())


def test_unassisted_run_with_encoder_noise_is_not_an_assist(spec):
    """A motor master holding still shows encoder noise: not an oscillation to judge (the
    baseline phase read as an ~11 Hz assist)."""
    run = runs.penetration_trials_run([(1.97, 0.0)], motor_noise_m=2e-6)
    g = verdicts_of(validate_run(run, spec), "penetration")
    assert all(v.status == "inconclusive" and "unassisted" in v.reason for v in g.values())
    assert g["mean_force_reduction"].details["trials"][0]["assist_hz"] == 0.0


def test_assist_frequency_and_means_over_a_short_deflection_phase(spec):
    """A 0.13 s deflection phase holds 2.6 periods of 20 Hz: the frequency comes from the
    half-cycles (an FFT of the window resolves only ~8 Hz), and a pressure ripple 4x the
    mean is fitted out of the mean instead of leaving its partial-period residue."""
    base = runs.penetration_trials_run([(1.97, 0.0)], rise_s=0.2)
    ripple = 4 * 1.2 / 0.675e-4 / 2  # 4x the assisted trial's mean pressure
    run = runs.penetration_trials_run([(1.2, 20.0)], rise_s=0.13, pressure_ripple_pa=ripple)
    g = verdicts_of(validate_run(run, spec, baseline=base), "penetration")
    d = g["mean_pressure_reduction"].details
    assert d["trials"][0]["assist_hz"] == pytest.approx(20.0, abs=0.3)
    # means scale with the peak on a linear rise: the window lengths do not matter
    assert g["mean_pressure_reduction"].value == pytest.approx(g["mean_force_reduction"].value, abs=0.02)
    assert g["mean_force_reduction"].value == pytest.approx(1 - 1.2 / 1.97, abs=0.03)
