"""Run metadata fields defined once (mrlab.runmeta): values round-trip through their
stored text, every key a check reads is accepted by the form, the CLI and OpenAPI."""

from __future__ import annotations

import ast
import importlib
import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrlab.ingest.meta import RunMeta
from mrlab.kinds import KINDS
from mrlab.runmeta import BY_KEY, INPUTS, META_FIELDS, MetaFieldError, as_text, epoch_ns, from_text, parse_meta
from mrlab.units import FT_M

SRC = Path(__file__).resolve().parents[1] / "src" / "mrlab"


def _module_name(path: Path) -> str:
    return ".".join(path.relative_to(SRC.parent).with_suffix("").parts)


def _key_of(node: ast.expr, module: str) -> str | None:
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.Name):  # a named constant (META_SWITCH = "...") or an imported one
        value = getattr(importlib.import_module(module), node.id, None)
        return value if isinstance(value, str) else None
    return None


def _is_meta(node: ast.expr) -> bool:
    """`<x>.metadata` or a local `meta` (the run's metadata map)."""
    return (isinstance(node, ast.Attribute) and node.attr == "metadata") or (isinstance(node, ast.Name)
                                                                            and node.id == "meta")


def metadata_reads() -> dict[str, list[str]]:
    """Metadata keys read by validation code: key -> where (module:line)."""
    found: dict[str, list[str]] = {}
    files = [*sorted((SRC / "validate").rglob("*.py")), SRC / "services" / "validator.py",
             SRC / "store" / "catalog" / "lite.py"]  # the baseline rule, shared by both catalog paths
    for path in files:
        module = _module_name(path)
        for node in ast.walk(ast.parse(path.read_text())):
            arg = None
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "get"
                    and _is_meta(node.func.value) and node.args):
                arg = node.args[0]
            elif isinstance(node, ast.Subscript) and _is_meta(node.value):
                arg = node.slice
            if arg is not None:
                key = _key_of(arg, module)
                assert key is not None, f"{module}:{node.lineno}: a metadata read this test cannot resolve"
                found.setdefault(key, []).append(f"{module}:{node.lineno}")
    return found


def test_the_scan_finds_the_reads_we_know_of():
    reads = metadata_reads()
    assert {"tubing_length_m", "angle_feedback_on_s", "kind", "baseline_run"} <= set(reads), reads


def test_every_metadata_key_a_check_reads_is_accepted_by_form_cli_and_openapi(tmp_path):
    from mrlab.api.app import create_app
    from mrlab.cli.runs import ingest
    from mrlab.settings import Settings

    form = create_app(Settings(data_dir=tmp_path)).openapi()["paths"]["/api/v1/runs"]["post"]["requestBody"]
    props = form["content"]["multipart/form-data"]["schema"]["properties"]
    dests = {p.name for p in ingest.params}
    for key, where in metadata_reads().items():
        assert key in BY_KEY, f"{key} (read at {where}) is not a run metadata field"
        assert BY_KEY[key].input, f"{key} (read at {where}) cannot be given by a user"
        assert key in props and props[key].get("description"), f"{key} missing from the upload form's OpenAPI"
        assert key in dests, f"{key} has no `mrlab ingest` flag"
        assert parse_meta({"rig": "r", key: _sample(BY_KEY[key])})[key] is not None


def _sample(f):
    if f.choices:
        return f.choices[0]
    if f.type is float:
        return "1.5"
    if f.type is int:
        return "1700000000"
    if f.type is list:
        return "a,b"
    return "run_abc"


# -- values -----------------------------------------------------------------------

def _values(f) -> st.SearchStrategy:
    text = st.text(st.characters(blacklist_categories=("Cs", "Cc"), blacklist_characters=","), min_size=1,
                   max_size=min(f.max_length or 40, 40)).map(str.strip).filter(bool)
    if f.choices:
        return st.sampled_from(f.choices)
    if f.pattern:
        return st.from_regex(r"\A[A-Za-z0-9][A-Za-z0-9_-]{0,30}\Z")
    if f.type is float:
        lo = f.gt if f.gt is not None else f.ge
        return st.floats(min_value=lo, max_value=f.lt, exclude_min=f.gt is not None, exclude_max=True,
                         allow_nan=False)
    if f.type is int:
        return st.integers(min_value=10**12, max_value=2**62)
    if f.type is list:
        return st.lists(text, max_size=4, unique=True)
    if f.type is bool:
        return st.booleans()
    return text


STORED_INPUTS = [f for f in INPUTS if f.alias_of is None]


@settings(max_examples=200, deadline=None)
@given(st.fixed_dictionaries({"rig": _values(BY_KEY["rig"])},
                             optional={f.key: _values(f) for f in STORED_INPUTS if f.key != "rig"}))
def test_values_round_trip_through_their_stored_text(values):
    parsed = parse_meta(values)
    text = as_text(parsed)
    assert all(isinstance(v, str) for v in text.values())
    back = from_text(text)
    assert set(back) == {k for k, v in parsed.items() if v not in (None, [])}
    for key, v in back.items():
        assert BY_KEY[key].same(v, parsed[key]), key
    assert RunMeta(**text).as_metadata() == text  # the form's text gives the same run metadata


def test_aliases_convert_and_must_agree():
    assert math.isclose(parse_meta({"rig": "r", "tubing_length_ft": "40"})["tubing_length_m"], 40 * FT_M)
    assert parse_meta({"rig": "r", "tubing_length_ft": 10, "tubing_length_m": 10 * FT_M})["tubing_length_m"] > 0
    with pytest.raises(MetaFieldError) as err:
        parse_meta({"rig": "r", "tubing_length_m": "3", "tubing_length_ft": "40"})
    assert err.value.field == "tubing_length_ft" and "disagrees" in err.value.reason
    assert parse_meta({"rig": "r", "clock_epoch": "2026-12-01T10:00:00Z"})["clock_epoch_ns"] == 1796119200 * 10**9


@pytest.mark.parametrize("name, value, words", [
    ("kind", "chrip", "unknown experiment kind"),
    ("tubing_length_m", "-1", "must be > 0"),
    ("tubing_length_m", "nan", "finite"),
    ("tubing_length_ft", "forty", "not a number"),
    ("tubing_length_ft", "5e-324", "must be > 0 m"),  # > 0 ft, but 0.0 m once converted
    ("angle_feedback_on_s", "-0.5", "must be >= 0"),
    ("configuration", "outside", "unknown value"),
    ("baseline_run", "../etc", "must match"),
    ("tags", "x" * 65, "longer than 64"),
    ("clock_epoch", "yesterday", "not a whole number"),
    ("simulated", "true", "may not be changed"),
    ("nope", "1", "unknown field"),
])
def test_bad_values_name_the_field(name, value, words):
    with pytest.raises(MetaFieldError) as err:
        parse_meta({"rig": "r", name: value})
    assert err.value.field == name and words in err.value.reason, err.value


def test_rig_is_required_and_empty_values_are_absent():
    with pytest.raises(MetaFieldError, match="rig: required"):
        parse_meta({"kind": "chirp"})
    assert parse_meta({"rig": "r", "kind": "", "tags": " , "}) == {"rig": "r"}


def test_epoch_accepts_ns_s_and_iso():
    assert epoch_ns(1_700_000_000) == 1_700_000_000 * 10**9
    assert epoch_ns("1700000000.5") == 1_700_000_000_500_000_000
    assert epoch_ns(1_700_000_000_123_456_789) == 1_700_000_000_123_456_789
    assert epoch_ns("2026-12-01T10:00:00") == 1796119200 * 10**9


def test_definitions_are_consistent():
    keys = [f.key for f in META_FIELDS]
    assert len(keys) == len(set(keys))
    flags = [c for f in META_FIELDS for c in f.cli]
    assert len(flags) == len(set(flags))
    for f in META_FIELDS:
        assert f.description.endswith("."), f.key
        assert f.alias_of is None or f.alias_of in BY_KEY
        assert not (f.editable and not f.input)
    assert tuple(BY_KEY["kind"].choices) == tuple(KINDS)


def test_readme_lists_every_field_a_user_may_give():
    readme = (SRC.parents[1] / "README.md").read_text()
    table = readme[readme.index("| field | flag |"):readme.index("An unknown field or a bad value")]
    for f in INPUTS:
        assert f"`{f.key}`" in table, f.key
        assert all(f"`--{c}`" in table for c in f.cli), f.key
