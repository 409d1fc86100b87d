"""Geometry file: the default loads and matches SPECS; bad files fail naming the key."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrlab.errors import SpecError
from mrlab.kinematics import Geometry, angle_limits, load_geometry, parse_geometry, stroke_limits

DEFAULT = Path(__file__).resolve().parents[2] / "src" / "mrlab" / "kinematics" / "geometry.toml"


def test_default_geometry_carries_the_published_values():
    g = load_geometry()
    assert g is load_geometry()  # cached
    assert g.arch_radius_m == pytest.approx(0.30)  # G1
    assert g.rail_length_m == pytest.approx(0.108)  # G2
    assert g.arch_rotation_max_rad == pytest.approx(math.radians(20))  # G8
    assert g.needle_cylinder_m == pytest.approx(0.116)  # G5
    assert g.needle_length_m == pytest.approx(0.12)  # K2
    # G10: angulation stroke > 4 in, within the rail (G2)
    lo, hi = stroke_limits(g)
    assert hi - lo > 4 * 0.0254 and hi - lo <= g.rail_length_m
    lim = angle_limits(g)
    assert lim["sagittal"] == pytest.approx((math.radians(-40), math.radians(21)))
    assert lim["axial"] == pytest.approx((math.radians(-65.5), math.radians(50)))
    # G7: the pivot (skin entry) sits 10-20 cm below the arch
    assert 0.10 <= -g.pivot_z_m <= 0.20


def test_load_geometry_from_a_path_equals_the_default(tmp_path):
    p = tmp_path / "g.toml"
    p.write_text(DEFAULT.read_text())
    assert load_geometry(p) == load_geometry()


def _edited(key: str, value: str) -> str:
    lines = []
    for line in DEFAULT.read_text().splitlines():
        if line.split("=")[0].strip() == key:
            line = f"{key} = {value}"
        lines.append(line)
    return "\n".join(lines)


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("link1_m", "-0.1", "'link1_m' must be > 0"),
        ("stroke_max_m", "0.2", "stroke_max_m"),
        ("coupler_angle_deg", "190", "coupler_angle_rad"),
        ("link2_m", "0.01", "four-bar cannot close"),
        ("pivot_arm_angle_deg", "-30", "pivot below the four-bar plane"),
        ("sagittal_max_deg", "-50", "sagittal_min_rad"),
        ("link1_m", '"long"', "must be a number"),
    ],
)
def test_bad_values_raise_spec_error_naming_the_key(key, value, message):
    with pytest.raises(SpecError, match=message):
        parse_geometry(_edited(key, value), "edited.toml")


def test_unknown_missing_and_malformed_files_are_refused():
    text = DEFAULT.read_text()
    with pytest.raises(SpecError, match="unknown geometry key 'lenght_m'"):
        parse_geometry(text + "\n[extra]\nlenght_m = 1.0\n")
    without = "\n".join(line for line in text.splitlines() if not line.startswith("link2_m"))
    with pytest.raises(SpecError, match="missing geometry keys \\['link2_m'\\]"):
        parse_geometry(without)
    with pytest.raises(SpecError, match="not valid TOML"):
        parse_geometry("link1_m = = 2")


def test_geometry_constructor_validates_directly():
    g = load_geometry()
    fields = {k: getattr(g, k) for k in g.__dataclass_fields__}
    fields["coupler_m"] = float("nan")
    with pytest.raises(ValueError, match="'coupler_m' must be a finite number"):
        Geometry(**fields)


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=200))
def test_parser_turns_any_text_into_a_geometry_or_a_spec_error(text):
    try:
        parse_geometry(text, "fuzz.toml")
    except SpecError as err:
        assert str(err).startswith("fuzz.toml: ")


@settings(max_examples=100, deadline=None)
@given(st.sampled_from(["arch_radius_m", "needle_length_m", "needle_cylinder_m", "pivot_arm_m"]),
       st.floats(0.9, 1.1))
def test_edited_values_round_trip_through_the_file(key, factor):
    value = getattr(load_geometry(), key) * factor
    g = parse_geometry(_edited(key, repr(value)))
    assert getattr(g, key) == value
