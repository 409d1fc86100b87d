"""Spec files: loading, versions, and a clear SpecError for every kind of malformed file."""

import math
import re
import shutil

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mrlab.api.problem_types import problem_body
from mrlab.errors import SpecError
from mrlab.validate import CHECKS, KNOWN_SPEC_IDS, load_spec, parse_spec, spec_versions
from mrlab.validate.spec import Rule, specs_dir

MINIMAL = """
version = "v7"
[constants]
rail_length_m = 0.108
[groups.limits]
kinds = ["*"]
[groups.limits.verdicts.stroke]
spec_ids = ["G2"]
unit = "m"
limit = "max"
threshold = 0.054
"""


def test_v1_loads_and_is_latest():
    s = load_spec()
    assert s.version == spec_versions()[-1]
    v1 = load_spec("v1")
    assert set(v1.groups) == set(CHECKS)  # v1 configures every check group
    for g in v1.groups.values():
        assert set(g.rules) <= CHECKS[g.name].verdicts
        for r in g.rules.values():
            assert r.spec_ids or r.note, r.check_id


def test_spec_ids_match_specs_md(shared_dir):
    text = (shared_dir / "SPECS.md").read_text()
    ids = set(re.findall(r"^\| ([GANCMK]\d+) \|", text, flags=re.M))
    assert ids == KNOWN_SPEC_IDS


def test_v1_thresholds_cite_the_published_figures():
    s = load_spec("v1")
    dz = s.groups["motion_transmission"].rules["dead_zone"]
    assert dz.nominal == pytest.approx(2.5e-3) and dz.spec_ids == ("A2",)
    assert s.constant("fault_sigma_pa") == pytest.approx(3 * 6894.757, rel=1e-5)
    assert s.constant("angulation_piston_area_m2") == pytest.approx(4.1e-4)


def test_versions_sorted_numerically_and_history_kept(tmp_path):
    for v in ("v1", "v2", "v10"):
        (tmp_path / f"{v}.toml").write_text(MINIMAL.replace('"v7"', f'"{v}"'))
    assert spec_versions(tmp_path) == ["v1", "v2", "v10"]
    assert load_spec(directory=tmp_path).version == "v10"
    assert load_spec("v2", directory=tmp_path).version == "v2"
    with pytest.raises(SpecError, match="unknown spec version 'v3'"):
        load_spec("v3", directory=tmp_path)


def test_file_name_and_declared_version_must_agree(tmp_path):
    (tmp_path / "v2.toml").write_text(MINIMAL)
    with pytest.raises(SpecError, match="declares version 'v7'"):
        load_spec("v2", directory=tmp_path)


def test_empty_folder(tmp_path):
    with pytest.raises(SpecError, match="no spec files"):
        load_spec(directory=tmp_path)


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda t: t + "\n[[[", "not valid TOML"),
        (lambda t: t.replace('"v7"', '"seven"'), "version"),
        (lambda t: t.replace('["G2"]', '["G2", "Z9"]'), r"unknown SPECS.md IDs \['Z9'\]"),
        (lambda t: t.replace('["G2"]', "[]"), "needs a note"),
        (lambda t: t.replace('"max"', '"most"'), "limit must be"),
        (lambda t: t.replace("threshold = 0.054", 'threshold = "x"'), "must be a number"),
        (lambda t: t.replace('"max"', '"within"'), r"\[low, high\]"),
        (lambda t: t.replace('unit = "m"', 'unit = "mm"'), "unit must be"),
        (lambda t: t.replace("groups.limits]", "groups.nonsense]").replace("groups.limits.", "groups.nonsense."), "unknown check group"),
        (lambda t: t.replace("verdicts.stroke", "verdicts.strokes"), "unknown verdicts"),
        (lambda t: t.replace('["*"]', '["tango"]'), "unknown kinds"),
        (lambda t: t + "tolerance = -1\n", "tolerance"),
        (lambda t: t + "colour = 'red'\n", "unknown keys"),
    ],
)
def test_malformed_specs_raise_spec_error(edit, match):
    with pytest.raises(SpecError, match=match) as exc:
        parse_spec(edit(MINIMAL), source="bad.toml")
    assert "bad.toml" in str(exc.value)
    assert problem_body(exc.value)["status"] == 422


def test_copy_of_v1_with_bad_id_is_rejected(tmp_path):
    shutil.copy(specs_dir() / "v1.toml", tmp_path / "v1.toml")
    text = (tmp_path / "v1.toml").read_text().replace('spec_ids = ["A2"]', 'spec_ids = ["A22"]', 1)
    (tmp_path / "v1.toml").write_text(text)
    with pytest.raises(SpecError, match="A22"):
        load_spec("v1", directory=tmp_path)


finite = st.floats(-1e6, 1e6, allow_nan=False)


@given(lo=finite, width=st.floats(0, 1e3), tol=st.floats(0, 10), value=finite)
def test_rule_judgement_properties(lo, width, tol, value):
    hi = lo + width
    for limit, a, b in (("min", lo, math.inf), ("max", -math.inf, hi), ("within", lo, hi)):
        r = Rule("g.v", ("G2",), "m", limit, a, b, tol)
        status, thr, margin = r.judge(value)
        inside = (a - tol) <= value <= (b + tol)
        assert (status == "pass") == inside
        assert (margin >= 0) == inside
        assert abs(abs(margin) - abs(value - thr)) <= 1e-9 * max(1.0, abs(value), abs(thr))


def test_judge_refuses_nan():
    with pytest.raises(ValueError, match="non-finite"):
        Rule("g.v", ("G2",), "m", "max", -math.inf, 1.0).judge(float("nan"))


def test_missing_param_or_constant_is_caught_at_load(tmp_path):
    text = (specs_dir() / "v1.toml").read_text()
    with pytest.raises(SpecError, match=r"groups.motion_transmission.params: missing \['engage_m'\]"):
        parse_spec(text.replace("engage_m = 0.2e-3", ""), source="v1.toml")
    with pytest.raises(SpecError, match="fault_sigma_pa"):
        parse_spec(re.sub(r"^fault_sigma_pa = .*$", "", text, flags=re.M), source="v1.toml")


def test_v1_fault_sigma_constant_matches_its_rule():
    s = load_spec("v1")
    assert s.groups["virtual_fixture"].rules["fault_threshold"].lo == s.constant("fault_sigma_pa")
