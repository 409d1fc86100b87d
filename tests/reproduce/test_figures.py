"""The reproduction's figures file and sampling: held-out figures are cited by no
parameter source, each figure names a spec verdict with its paper value inside its
band, roles follow the parameter sources, draws stay within tolerance and stratify."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mrlab.reproduce.figures import calibrated_figures, calibration_ids, held_out, held_out_leaks, load_figures
from mrlab.reproduce.montecarlo import distribution
from mrlab.reproduce.sampling import draw, sampled_names
from mrlab.sim.parameters import load_parameters, parameter_info
from mrlab.validate import load_spec


def test_held_out_figures_are_cited_by_no_parameter():
    cited = calibration_ids()
    assert not held_out_leaks(), f"parameters calibrated on held-out figures: {held_out_leaks()}"
    assert {"A6", "A1", "C1", "N2"} <= set(cited)  # the calibration targets the parameter file names
    # C4's figures calibrate the C3 experiment's unpublished inputs (protocol inputs and the
    # operator's drift): every figure of the ID, none named apart
    figs = calibrated_figures()
    c3 = {"angle_compensation.pose_q1_m", "angle_compensation.pose_q2_m", "angle_compensation.path_speed",
          "operator_drift_m"}
    for x in ("theta_rms_open", "phi_rms_open", "theta_rms_closed", "phi_rms_closed", "theta_improvement",
              "phi_improvement"):
        assert set(figs[f"angle_compensation.{x}"]) == c3, x


def test_a_source_citing_a_held_out_figure_is_caught(tmp_path):
    """A parameter source naming a held-out figure (or its whole ID, when the ID is held
    out) is a leak; naming only other figures of the same ID is not. On a copy of the
    parameter file that holds out C4's closed-loop figures one by one (the file itself
    calibrates all of C4) and plants the citation in one parameter's source: the leaks
    that parameter makes."""
    from mrlab.sim.parameters import PARAMETERS_FILE

    held = 'held_out = ["A2", "A5", "N1", "N3", "N4", "C2"'
    closed = ", ".join(f'"angle_compensation.{x}"' for x in ("theta_improvement", "phi_improvement",
                                                             "theta_rms_closed", "phi_rms_closed"))
    base = PARAMETERS_FILE.read_text()
    assert held in base
    base = base.replace(held, held + ", " + closed)
    old = 'source = "estimated: the operator reproduces'
    cases = {"calibrated (C4 closed loop: angle_compensation.phi_rms_closed) ": {"angle_compensation.phi_rms_closed"},
             "calibrated (C4 open loop: angle_compensation.phi_rms_open) ": set(),
             "calibrated (N3 transparency) ": {"insertion_force.transparency_push", "insertion_force.transparency_pull",
                                                "insertion_force.transparency_push_long_line",
                                                "insertion_force.transparency_pull_long_line"},
             "calibrated (C4 rms) ": {"angle_compensation.theta_improvement", "angle_compensation.phi_improvement",
                                      "angle_compensation.theta_rms_closed", "angle_compensation.phi_rms_closed"}}
    for k, (cite, leaks) in enumerate(cases.items()):
        alt = tmp_path / f"p{k}.toml"
        assert old in base
        alt.write_text(base.replace(old, 'source = "' + cite + old.removeprefix('source = "')))
        planted = {cid for cid, names in held_out_leaks(alt).items() if "operator_tracking_gain" in names}
        assert planted == leaks, cite


def test_figures_against_the_spec():
    figs = load_figures(load_spec())
    assert len(figs) >= 20
    ids = {f.spec_id for f in figs}
    assert {"A1", "A2", "A3", "A4", "A5", "A6", "N1", "N2", "N3", "N4", "N5", "C1", "C2", "C4"} <= ids
    for f in figs:
        assert all(L in (15.0, 30.0, 40.0, 45.0) for L in f.lengths_ft), f
        if not f.lengths_ft:  # published at no length: a prediction only, judged against no band
            assert f.lo is None and f.hi is None, f
            continue
        assert f.paper is not None and f.lo is not None and f.lo <= f.paper <= f.hi, f
        if f.spec_id in held_out() or f.check_id in held_out():
            assert f.role == "prediction", f
    role = {f.check_id: f.role for f in figs}
    assert role["frequency_response.bandwidth"] == "calibration" and role["motion_transmission.dead_zone"] == "prediction"
    assert {role[f"angle_compensation.{x}"] for x in ("theta_rms_open", "phi_rms_open", "theta_improvement",
                                                      "phi_improvement", "theta_rms_closed", "phi_rms_closed")} == {"calibration"}


def test_agreement_classes():
    f = next(f for f in load_figures(load_spec()) if f.check_id == "frequency_response.delay")
    assert f.agreement(0.1, 0.09, 0.11) == "inside"
    assert f.agreement(0.14, 0.12, 0.16) == "overlaps"
    assert f.agreement(0.3, 0.2, 0.4) == "outside"


def test_draws_within_tolerance_and_stratified():
    info = parameter_info()
    nom = load_parameters()
    n = 8
    ds = draw(n, seed=3)
    assert draw(n, seed=3)[5] == ds[5]  # reproducible
    for name in sampled_names():
        v = np.array([getattr(d, name) for d in ds])
        tol = info[name].tolerance
        lo, hi = getattr(nom, name) - tol, getattr(nom, name) + tol
        if not name.endswith("stiction_n"):  # stiction may be raised to the draw's coulomb friction
            assert np.all((v >= lo - 1e-12 * abs(hi)) & (v <= hi + 1e-12 * abs(hi))), name
            strata = np.floor((v - lo) / (hi - lo) * n).astype(int)
            assert sorted(strata) == list(range(n)), name  # Latin hypercube: one draw per stratum
    for d in ds:
        assert d.angulation_stiction_n >= d.angulation_coulomb_n and d.insertion_stiction_n >= d.insertion_coulomb_n
    with pytest.raises(ValueError):
        draw(0)


def test_distribution_percentiles():
    d = distribution(list(range(101)) + [math.nan], ["pass"] * 101 + ["inconclusive"])
    assert (d.n, d.median, d.p5, d.p95, d.n_missing) == (101, 50.0, 5.0, 95.0, 1)
    assert d.statuses == {"pass": 101, "inconclusive": 1}
    assert distribution([math.nan]).n == 0


def test_bands_have_one_owner_the_parameter_file(tmp_path):
    """The agreement bands are the parameter file's [agreement] table (the issue: "a
    two-sided agreement band stated in the parameter file"); no second figures file exists,
    and a band edited there is the band the reproduction uses."""
    from mrlab.reproduce import figures
    from mrlab.sim.parameters import PARAMETERS_FILE, load_parameters

    assert figures.FIGURES_FILE == PARAMETERS_FILE
    assert not list(Path(figures.__file__).parent.glob("*.toml"))
    text = PARAMETERS_FILE.read_text().replace('band = [0.08, 0.125]', 'band = [0.07, 0.13]')
    alt = tmp_path / "parameters.toml"
    alt.write_text(text)
    f = next(f for f in load_figures(load_spec(), alt) if f.check_id == "frequency_response.delay")
    assert (f.lo, f.hi) == (0.07, 0.13)
    assert load_parameters(alt) == load_parameters()  # the [agreement] table is no parameter
    assert held_out(alt) == held_out() and "N3" in held_out(alt)
