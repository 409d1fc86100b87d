"""`mrlab runs edit|audit` and `mrlab ingest` of the same bytes with other metadata."""

from __future__ import annotations

import json
import math

import pytest

from mrlab.cli import exits
from mrlab.cli.main import main
from mrlab.units import FT_M
from tests.helpers import bench_csv


@pytest.fixture
def env(tmp_path, monkeypatch):
    monkeypatch.setenv("MRLAB_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.setenv("MRLAB_AUTO_VALIDATE", "true")
    return tmp_path


def _json(capsys):
    return json.loads(capsys.readouterr().out)


def test_ingest_accepts_feedback_time_and_warns_on_a_reupload(env, capsys):
    csv = env / "run.csv"
    csv.write_bytes(bench_csv(800))
    assert main(["ingest", "--json", str(csv), "--rig", "rig-a", "--kind", "angle_compensation", "--feedback-on-s", "4.5",
                 "--baseline", "run_x"]) == 0
    run_id = _json(capsys)["run_id"]
    assert main(["runs", "show", "--json", run_id]) == 0
    meta = _json(capsys)["metadata"]
    assert meta["angle_feedback_on_s"] == "4.5" and meta["baseline_run"] == "run_x"

    assert main(["ingest", "--json", str(csv), "--rig", "rig-a", "--kind", "chirp", "--tubing-ft", "40"]) == 0
    out = _json(capsys)
    assert out["created"] is False and out["run_id"] == run_id
    fields = sorted(w.split("'")[1] for w in out["warnings"])
    assert fields == ["kind", "tubing_length_m"], out["warnings"]
    assert all(f"mrlab runs edit {run_id}" in w for w in out["warnings"])

    assert main(["ingest", "--json", str(csv), "--rig", "rig-a", "--feedback-on-s", "later"]) == exits.BAD_INPUT
    assert "angle_feedback_on_s" in capsys.readouterr().err


def test_runs_edit_then_audit(env, capsys):
    csv = env / "run.csv"
    csv.write_bytes(bench_csv(1500))
    assert main(["ingest", "--json", str(csv), "--rig", "rig-a", "--kind", "staircase", "--tags", "nightly"]) == 0
    run_id = _json(capsys)["run_id"]

    assert main(["runs", "edit", run_id, "--kind", "free", "--tubing-ft", "30", "--feedback-on-s", "2",
                 "--tag", "reviewed", "--untag", "nightly", "--who", "ana", "--json"]) == 0
    out = _json(capsys)
    assert {c["field"] for c in out["changes"]} == {"kind", "tubing_length_m", "angle_feedback_on_s", "tags"}
    assert out["verdict"] is not None and out["warnings"] == []
    assert main(["runs", "show", "--json", run_id]) == 0
    shown = _json(capsys)
    assert shown["kind"] == "free" and math.isclose(shown["tubing_length_m"], 30 * FT_M)
    assert shown["tags"] == ["reviewed"]
    assert main(["validate", run_id, "--json"]) in (exits.OK, exits.SPEC_FAILED)  # cached: the validation made after the edit
    again = _json(capsys)
    assert again["cached"] is True and again["kind"] == "free" and again["status"] == out["verdict"]

    assert main(["runs", "edit", run_id, "--clear", "angle_feedback_on_s", "--json"]) == 0
    assert _json(capsys)["changes"] == [{"field": "angle_feedback_on_s", "old": "2.0", "new": None}]
    assert main(["runs", "audit", run_id, "--json"]) == 0
    audit = _json(capsys)
    assert [a["field"] for a in audit] == ["kind", "tubing_length_m", "angle_feedback_on_s", "tags",
                                           "angle_feedback_on_s"]
    assert audit[0]["who"] == "ana" and audit[-1]["who"].startswith("cli:")
    assert main(["runs", "audit", run_id]) == 0
    assert "(5 changes)" in capsys.readouterr().out


def test_runs_edit_refuses_bad_values_and_empty_edits(env, capsys):
    csv = env / "run.csv"
    csv.write_bytes(bench_csv(300))
    assert main(["ingest", "--json", str(csv), "--rig", "rig-a"]) == 0
    run_id = _json(capsys)["run_id"]
    assert main(["runs", "edit", run_id, "--kind", "chrip"]) == exits.BAD_INPUT
    assert "kind" in capsys.readouterr().err
    assert main(["runs", "edit", run_id, "--tubing-m", "-4"]) == exits.BAD_INPUT
    assert "tubing_length_m" in capsys.readouterr().err
    assert main(["runs", "edit", run_id, "--baseline", "run_missing"]) == exits.BAD_INPUT
    assert "baseline_run" in capsys.readouterr().err
    assert main(["runs", "edit", run_id]) == exits.USAGE
    assert main(["runs", "edit", "run_nope", "--notes", "x"]) == exits.NOT_FOUND
    assert main(["runs", "audit", run_id, "--json"]) == 0
    assert _json(capsys) == []
