"""The twin fit on simulator runs with known parameters (the operator's hand on the
insertion handle, as on every bench run): recovered within their 95 % intervals; and
refusals: parameters a run does not excite are reported unidentifiable with a reason and
no number, a run the model cannot replay is refused.
(The full grid and its coverage: `python -m mrlab.twin.coverage`, docs/accuracy-twin.md.)"""

from __future__ import annotations

import math

import pytest

from mrlab.twin import Unfittable, fit_run
from mrlab.twin.coverage import Case, run_case


@pytest.mark.parametrize("case", [Case("staircase", 30.0, "low_friction_more_air", 2, ripple=False),
                                  Case("insertion_steps", 15.0, "low_friction_more_air", 3, ripple=False)],
                         ids=lambda c: c.label)
def test_recovers_known_parameters(case):
    true, fit, _ = run_case(case)
    est = fit.by_name()
    fitted = [e for e in fit.estimates if e.kind == "physical" and e.identifiable]
    assert len(fitted) >= 3, [(e.name, e.reason) for e in fit.estimates]
    for e in fitted + [e for e in fit.estimates if e.kind == "offset" and e.identifiable]:
        t = true[e.name]
        assert e.lo <= t <= e.hi, (e.name, t, e.value, e.lo, e.hi)
        if e.kind == "physical":
            assert e.lo > 0 and e.hi / e.lo < 4.0 and abs(e.value / t - 1) < 0.05
    # the axis the protocol does not drive: refused, with its reason, no number
    other = "insertion" if case.protocol == "staircase" else "angulation"
    e = est[f"{other}_coulomb_n"]
    assert not e.identifiable and e.value is None and e.lo is None and "not excited" in e.reason
    assert fit.converged and fit.elapsed_s > 0 and math.isfinite(fit.rms[fit.details["signals"][0]])
    if case.protocol == "insertion_steps":  # the breakaway's profile scan, as the fit's details say
        scan = fit.details["breakaway"]["insertion_stiction_n"]
        assert scan["evaluations"] >= 20 and scan["reaches_scan_end"] == [False, False]
        # from the sliding friction (as fitted before the last scan) up
        assert scan["scanned_n"][0] == pytest.approx(est["insertion_coulomb_n"].value, rel=0.05)
        assert scan["scanned_n"][0] <= est["insertion_stiction_n"].value <= scan["scanned_n"][1]
    else:
        assert fit.details["breakaway"] == {}


def test_insertion_run_without_a_breakaway_refuses_the_breakaway_force():
    from mrlab.protocols import get_protocol
    from mrlab.sim import simulate

    # the held handle moves 0.17 mm: the slave's seal never breaks away (it sticks inside
    # its dead zone), so nothing bounds the breakaway force from above, nor the sliding
    # friction; the air compliance shows in the line pressure and is still identified
    proto = get_protocol("insertion_steps").with_params(range_m=1.5e-4, big_step_m=1.5e-4, small_step_m=5e-5,
                                                         n_small_steps=2, chirp_s=4.0, chirp_amplitude_m=0.0)
    fit = fit_run(simulate(proto, seed=1)).by_name()
    e = fit["insertion_stiction_n"]
    assert not e.identifiable and e.value is None and "no breakaway" in e.reason
    assert not fit["insertion_coulomb_n"].identifiable and "not identifiable" in fit["insertion_coulomb_n"].reason
    air = fit["insertion_slave_air_m3"]
    assert air.identifiable and air.lo <= 1e-7 <= air.hi


def test_run_without_motion_reports_every_parameter_unidentifiable():
    from mrlab.protocols import get_protocol
    from mrlab.sim import simulate

    # a staircase of one zero-height step: the master never moves
    proto = get_protocol("staircase").with_params(lead_s=4.0, n_steps=1, tail_s=0.0, start_m=0.0, step_m=0.0)
    run = simulate(proto, seed=1)
    fit = fit_run(run)
    phys = [e for e in fit.estimates if e.kind == "physical"]
    assert phys and all(not e.identifiable and e.value is None for e in phys)
    assert all("not excited" in e.reason for e in phys)


def test_unfittable_runs_are_refused():
    from mrlab.sim import simulate

    run = simulate("trapezoid", seed=1)
    run.metadata.pop("tubing_length_m")
    with pytest.raises(Unfittable, match="tubing_length_m"):
        fit_run(run)
    run = simulate("trapezoid", seed=1)
    run.topics.pop("/slave/actuators")
    with pytest.raises(Unfittable, match="slave"):
        fit_run(run)


def test_unknown_parameter_names_are_refused():
    from mrlab.sim import simulate

    with pytest.raises(ValueError, match="unknown twin parameters"):
        fit_run(simulate("trapezoid", seed=1), names=("angulation_coulomb_n", "nonsense"))


@pytest.mark.slow
def test_insertion_grid_with_the_hand_recovers_within_intervals():
    """insertion_steps (short form) with the operator's hand, 15/30/45 ft x the four truths
    (friction, air and wall compliance off nominal), seed 1: model-correct runs (no ripple)
    are covered every time; with the stroke's friction ripple (model error) >= 85 %.
    ~4 CPU min (9 min wall at load 5); the table is docs/accuracy-twin.md."""
    from mrlab.twin.coverage import TRUTHS

    tally = {True: [0, 0], False: [0, 0]}
    for length in (15.0, 30.0, 45.0):
        for truth in TRUTHS:
            for ripple in (False, True):
                true, fit, _ = run_case(Case("insertion_steps", length, truth, 1, ripple=ripple))
                for e in fit.estimates:
                    if e.kind != "physical" or not e.name.startswith(("insertion", "tubing")):
                        continue
                    assert e.identifiable, (length, truth, ripple, e.name, e.reason)
                    tally[ripple][0] += 1
                    tally[ripple][1] += int(e.lo <= true[e.name] <= e.hi)
    assert tally[False][1] == tally[False][0], tally
    assert tally[True][1] >= 0.85 * tally[True][0], tally
