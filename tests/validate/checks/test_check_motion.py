"""Motion transmission (A1-A4) on synthetic staircases with a known dead zone and pressure."""

import pytest
import vruns as runs
from vruns import verdicts_of

from mrlab.units import PSI_PA
from mrlab.validate import validate_run


@pytest.fixture(scope="module")
def good(spec):
    return verdicts_of(validate_run(runs.staircase_run(), spec), "motion_transmission")


def test_dead_zone_recovered_within_0_2_mm(good):
    dz = good["dead_zone"]
    assert dz.status == "pass"
    assert dz.value == pytest.approx(2.5e-3, abs=0.2e-3)  # the tolerance
    assert dz.unit == "m" and dz.spec_ids == ("A2",)
    assert dz.threshold == pytest.approx(3.0e-3)  # 2.5 mm + 0.5 mm tolerance
    assert dz.margin == pytest.approx(dz.threshold - dz.value)
    assert dz.window_start_s < dz.window_end_s


def test_slopes_and_pearson_both_reported(good):
    for d in ("compression", "tension"):
        assert good[f"slope_{d}"].status == "pass"
        assert good[f"pearson_{d}"].status == "pass"
        # a backlash keeps the slope near 1 once engaged; the dead zone costs < 10 %
        assert 0.9 < good[f"slope_{d}"].value <= 1.0 + 1e-3
        assert good[f"slope_{d}"].details["pearson_r"] == pytest.approx(good[f"pearson_{d}"].value)


def test_hold_pressure_and_force(good):
    # settled 2.3 psi within 0.1 psi (noise 0.05 psi averaged over half a hold)
    assert good["hold_pressure_settled"].value == pytest.approx(2.3 * PSI_PA, abs=0.1 * PSI_PA)
    assert good["hold_pressure_peak"].value == pytest.approx(5.0 * PSI_PA, abs=0.3 * PSI_PA)
    assert good["holding_force"].value == pytest.approx(2.3 * PSI_PA * 4.1e-4, abs=0.1 * PSI_PA * 4.1e-4)
    assert all(good[n].status == "pass" for n in ("hold_pressure_settled", "hold_pressure_peak", "holding_force"))


@pytest.mark.parametrize("dz", [1.0e-3, 4.0e-3])
def test_other_dead_zones_recovered(spec, dz):
    v = verdicts_of(validate_run(runs.staircase_run(dead_zone_m=dz), spec), "motion_transmission")["dead_zone"]
    assert v.value == pytest.approx(dz, abs=0.2e-3)
    assert v.status == ("pass" if dz <= 3e-3 else "fail")
    if v.status == "fail":
        assert "above the limit" in v.reason and "A2" in v.reason


def test_high_settled_pressure_fails(spec):
    g = verdicts_of(validate_run(runs.staircase_run(settle_psi=5.0, peak_psi=8.0), spec), "motion_transmission")
    assert g["hold_pressure_settled"].status == "fail"
    assert g["holding_force"].status == "fail"  # 5 psi x 4.1 cm^2 = 14 N > 9 N
    assert g["hold_pressure_peak"].status == "fail"


def test_no_staircase_is_inconclusive(spec):
    run = runs.trapezoid_run(kind="staircase")
    g = verdicts_of(validate_run(run, spec), "motion_transmission")
    assert g and all(v.status == "inconclusive" for v in g.values())
    assert "staircase" in g["dead_zone"].reason


def test_missing_slave_is_not_applicable(spec):
    run = runs.staircase_run()
    del run.topics["/slave/actuators"]
    g = verdicts_of(validate_run(run, spec), "motion_transmission")
    assert all(v.status == "not_applicable" and "signals absent: slave_q1" in v.reason for v in g.values())
    assert len(g) == 8


def test_missing_pressure_only_affects_pressure_verdicts(spec):
    run = runs.staircase_run()
    del run.topics["/lines/pressure"]
    g = verdicts_of(validate_run(run, spec), "motion_transmission")
    assert g["dead_zone"].status == "pass"
    assert g["holding_force"].status == "not_applicable" and "line1" in g["holding_force"].reason
