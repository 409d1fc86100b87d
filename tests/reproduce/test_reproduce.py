"""A bounded reproduction end to end: one draw, two protocols, one length; every row
carries the paper's value where it was published, the simulated distribution and an
agreement class; the HTML names every figure."""

from __future__ import annotations

from mrlab.reproduce import render_html, reproduce


def test_bounded_reproduction():
    rep = reproduce(n_draws=1, lengths_ft=(15.0, 40.0), protocols=("chirp", "penetration"), workers=1)
    assert not rep["errors"]
    rows = {(r["check_id"], r["length_ft"]): r for r in rep["figures"]}
    delay40 = rows[("frequency_response.delay", 40.0)]
    assert delay40["paper"] == 0.1 and delay40["band"] and delay40["simulated"]["n"] == 1
    assert delay40["role"] == "calibration" and delay40["agreement"] in ("inside", "overlaps", "outside")
    delay15 = rows[("frequency_response.delay", 15.0)]
    assert delay15["paper"] is None and delay15["role"] == "prediction (length trend)"
    assert delay15["simulated"]["median"] < delay40["simulated"]["median"]  # the length trend: shorter line, less delay
    c1 = rows[("penetration.mean_force_reduction", 15.0)]
    assert c1["simulated"]["n"] == 1 and c1["role"] == "calibration"
    assert rows[("dynamic_tracking.lag", 40.0)]["agreement"] == "not measured"  # trapezoid not run
    assert "A2" in rep["held_out"] and rep["timing"]["wall_s"] > 0
    page = render_html(rep)
    assert page.count("<tr") == len(rep["figures"]) + 1 and "frequency_response.delay" in page


def test_a_figure_from_a_verdicts_details_is_measured():
    """C4's open-loop rms are details of the improvement verdicts: the task reports them
    under their own check_id, equal to what the validator measured, whatever the
    improvement's status (one 40 ft C3 run, ~4 CPU s)."""
    import math

    from mrlab.reproduce.montecarlo import Task, run_task
    from mrlab.sim import load_parameters, simulate
    from mrlab.validate import load_spec, validate_run

    obs = run_task(Task("angle_compensation", 40.0, 0, 1, load_parameters().to_json()))
    assert obs.error is None
    run = simulate("angle_compensation", tubing_length_m=40.0 * 0.3048, seed=1)
    v = {x.check_id: x for x in validate_run(run, load_spec()).verdicts}
    for ax in ("theta", "phi"):
        want = v[f"angle_compensation.{ax}_improvement"].details["open_rms_rad"]
        got, status = obs.values[f"angle_compensation.{ax}_rms_open"]
        assert got == want and status == v[f"angle_compensation.{ax}_improvement"].status
        assert 0.7 * math.radians({"theta": 3.81, "phi": 2.19}[ax]) < got < 1.3 * math.radians({"theta": 3.81, "phi": 2.19}[ax])
