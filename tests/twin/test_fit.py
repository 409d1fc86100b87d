"""The twin fit on simulator runs with known parameters: recovered within their 95 %
intervals; and refusals: parameters a run does not excite are reported unidentifiable
with a reason and no number, a run the model cannot replay is refused.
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
