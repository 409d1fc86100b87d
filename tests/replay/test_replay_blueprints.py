"""Dashboards: one per kind, saved as .rbl files Rerun accepts, whose view queries name
entities the exporter really writes."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import pytest
import rerun.blueprint as rrb

from mrlab.kinds import KINDS
from mrlab.replay import BLUEPRINT_VERSION, blueprint_for, blueprint_rbl, export_comparison, export_rrd
from tests.replay.replay_helpers import rerun_cli, rrd_rows, staircase_signals, with_events

DASHBOARDS = Path(__file__).resolve().parents[2] / "dashboards"


def blueprint_parts(path: Path) -> tuple[Counter, list[str]]:
    """(view classes, view-content queries) of an .rbl or an .rrd's blueprint store."""
    from rerun.chunk import RrdReader

    reader = RrdReader(str(path))
    classes: Counter = Counter()
    queries: list[str] = []
    for entry in reader.blueprints():
        for ch in reader.stream(store=entry):
            rb = ch.to_record_batch()
            if "ViewBlueprint:class_identifier" in rb.schema.names:
                for v in rb.column("ViewBlueprint:class_identifier").to_pylist():
                    classes[v[0] if isinstance(v, list) else v] += 1
            if "ViewContents:query" in rb.schema.names:
                for q in rb.column("ViewContents:query").to_pylist():
                    queries.extend(q)
    return classes, queries


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_every_kind_has_a_dashboard(kind):
    assert isinstance(blueprint_for(kind), rrb.Blueprint)


def test_unknown_kind_and_empty_roots_are_refused():
    with pytest.raises(ValueError, match="unknown experiment kind"):
        blueprint_for("motion")
    with pytest.raises(ValueError, match="roots"):
        blueprint_for("staircase", roots=())


def test_rbl_file_verifies_and_holds_the_views(tmp_path):
    out = blueprint_rbl("staircase", tmp_path / "staircase.rbl")
    res = rerun_cli("rrd", "verify", str(out))
    assert res.returncode == 0, res.stderr
    classes, queries = blueprint_parts(out)
    # staircase: 8 time series (q1, q2; tabs pressure, errors, z; tabs IMU/FK angle, angle
    # error, forces) + state lanes; 2 XY; 1 robot
    assert classes["TimeSeries"] == 8
    assert classes["2D"] == 2
    assert classes["3D"] == 1
    assert "/position/q1/**" in queries and "/robot/**" in queries


def test_mr_scan_dashboard_shows_images_not_robot(tmp_path):
    classes, queries = blueprint_parts(blueprint_rbl("mr_scan", tmp_path / "mr.rbl"))
    assert classes["3D"] == 0 and classes["2D"] == 1
    assert "/scanner/image" in queries and "/scanner/rois" in queries
    assert classes["TextDocument"] == 2 and "/scanner/results" in queries  # the results beside the image


def test_checked_in_dashboards_are_current():
    manifest = json.loads((DASHBOARDS / "manifest.json").read_text())
    assert manifest["blueprint_version"] == BLUEPRINT_VERSION, "run `python -m mrlab.replay dashboards`"
    assert set(manifest["kinds"]) == set(KINDS)
    for kind, name in manifest["kinds"].items():
        classes, _ = blueprint_parts(DASHBOARDS / name)
        assert sum(classes.values()) >= 3, kind


def _covered(query: str, entities: set[str]) -> bool:
    base = query.removesuffix("/**")
    return any(e == base or e.startswith(base + "/") for e in entities)


def test_staircase_views_point_at_exported_entities(tmp_path):
    out = export_rrd(with_events(staircase_signals(duration_s=3.0)), tmp_path / "s.rrd", kind="staircase",
                     recording_id="r")
    temporal, static = rrd_rows(out)
    entities = set(temporal) | set(static)
    _, queries = blueprint_parts(out)
    # every view of the staircase dashboard has data from this run, but for z and the
    # forces (their tabs stay empty: this run logs neither)
    missing = [q for q in queries if not _covered(q, entities)]
    assert sorted(missing) == ["/force/master/**", "/force/needle/**", "/position/z/**"], missing


def test_comparison_views_cover_both_roots(tmp_path):
    a, b = staircase_signals(duration_s=2.0), staircase_signals(duration_s=2.0, gain=1.0)
    out = export_comparison([("bench", a), ("sim", b)], tmp_path / "c.rrd", "trapezoid")
    _, queries = blueprint_parts(out)
    assert "/bench/position/q1/**" in queries and "/sim/position/q1/**" in queries
    assert not any(q.startswith("/position") for q in queries)  # nothing left at the single-run root
