"""The parameter file and its dataclass: every entry documented, names flat and complete,
changes validated, and the simulator actually running on the parameters it is given."""

from __future__ import annotations

import dataclasses

import pytest

from mrlab.sim import Robot, SimParameters, load_parameters, parameter_info, simulate
from mrlab.sim.parameters import SECTIONS, names
from mrlab.sim.params import P_NDELAY


def test_every_field_has_one_documented_entry():
    info = parameter_info()
    assert list(info) == [f.name for f in dataclasses.fields(SimParameters)]
    for name, p in info.items():
        assert p.section in SECTIONS and name == f"{p.section}_{name[len(p.section) + 1:]}"
        assert p.unit and p.source, name
        assert p.tolerance >= 0
        assert p.source.split(" ")[0].rstrip(":") in {"paper", "physics", "estimated", "calibrated", "numerical", "controller"}, name
        if p.tolerance > 0:
            assert p.low < p.value < p.high


def test_paper_figures_are_marked_as_such():
    info = parameter_info()
    assert info["angulation_slave_area_m2"].source.startswith("paper G3")
    assert info["insertion_slave_area_m2"].source.startswith("paper G6")
    assert info["sensors_imu_rate_hz"].source.startswith("paper C3")


def test_replace_validates_names_and_values():
    p = load_parameters()
    q = p.replace(angulation_coulomb_n=5.0)
    assert q.angulation_coulomb_n == 5.0 and p.angulation_coulomb_n == 6.5
    assert q["angulation"]["coulomb_n"] == 5.0
    assert q.changed() == {"angulation_coulomb_n": 5.0}
    with pytest.raises(ValueError, match="unknown parameter"):
        p.replace(angulation_no_such=1.0)
    with pytest.raises(ValueError, match="finite number"):
        p.replace(angulation_coulomb_n=float("nan"))
    with pytest.raises(ValueError, match="finite number"):
        p.replace(angulation_coulomb_n="x")
    with pytest.raises(ValueError, match="integration_substep_s"):
        p.replace(integration_substep_s=1e-2)
    with pytest.raises(ValueError, match="integration_line_segments"):
        p.replace(integration_line_segments=8.5)
    with pytest.raises(KeyError):
        p["no_section"]


def test_json_round_trip():
    p = load_parameters(tubing_wall_modulus_pa=2.5e7)
    assert SimParameters.from_json(p.to_json()) == p
    assert len(names()) == len(p.to_dict())


def test_the_simulator_runs_on_the_given_parameters():
    """A stiffer tube wall shortens the line delay (wave speed), so the slave of a
    slack-free step moves earlier; the run records the parameters it ran on."""
    soft = load_parameters()
    stiff = soft.replace(tubing_wall_modulus_pa=4 * soft.tubing_wall_modulus_pa)
    assert Robot(stiff, tubing_length_m=12.0).p[0, P_NDELAY] < Robot(soft, tubing_length_m=12.0).p[0, P_NDELAY]
    run = simulate("trapezoid", params=stiff)
    assert SimParameters.from_json(run.metadata["params"]) == stiff
    assert Robot({"angulation_coulomb_n": 5.0}, tubing_length_m=4.6).params.angulation_coulomb_n == 5.0
