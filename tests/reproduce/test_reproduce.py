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
