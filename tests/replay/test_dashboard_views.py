"""Each committed dashboard, loaded from its .rbl: its views and the entities they show;
the angulation dashboards show the IMU angle, the FK angle error, z and the forces; the
exported recording has readable verdict lane names, an absolute `message_log_time`
timeline beside `time`, and the tip and pivot labels on anchors apart from each other."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mrlab.kinds import KINDS
from mrlab.replay import entities as E
from mrlab.replay.blueprints import BLUEPRINT_VERSION
from mrlab.replay.export import export_rrd, lane_name
from tests.replay.test_replay_blueprints import blueprint_parts

DASHBOARDS = Path(__file__).resolve().parents[2] / "dashboards"
ANGULATION = ("staircase", "trapezoid", "chirp")


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_dashboard_lists_views_and_entities(kind: str) -> None:
    classes, queries = blueprint_parts(DASHBOARDS / f"{kind}.rbl")
    assert sum(classes.values()) >= 3 and queries, (kind, classes)
    assert all(q.startswith("/") and q.endswith("/**") or q.startswith("/") for q in queries), queries
    if kind in ANGULATION:
        for rel in (E.NEEDLE_ANGLE, E.NEEDLE_ANGLE_FK, E.ANGLE_ERROR, "position/z", E.NEEDLE_FORCE, E.MASTER_FORCE,
                    "position/q1", "position/q2", E.ROBOT):
            assert f"/{rel}/**" in queries, (kind, rel)
        assert classes["TimeSeries"] >= 8 and classes["3D"] == 1


def test_lane_names_read_plainly() -> None:
    assert lane_name("integrity.jitter@/lines/pressure") == "integrity.jitter-on-lines.pressure"
    assert lane_name("motion_transmission.dead_zone") == "motion_transmission.dead_zone"


def test_recording_has_absolute_timeline_and_plain_lanes(tmp_path, staircase) -> None:
    from rerun.chunk import RrdReader

    staircase.t0_ns = 1_700_000_000_000_000_000
    for frame in staircase.topics.values():
        frame.t_ns = frame.t_ns + staircase.t0_ns
    for ev in staircase.events:
        ev["t_ns"] += staircase.t0_ns
        if ev.get("topic") == "/validation/verdicts":
            ev["check_id"] = ev["check_id"] + "@/lines/pressure"
    out = export_rrd(staircase, tmp_path / "run.rrd", kind="staircase", recording_id="abs", blueprint_version=BLUEPRINT_VERSION)
    seen: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for ch in RrdReader(str(out)).stream():
        if ch.is_static:
            continue
        rb = ch.to_record_batch()
        if "time" in rb.schema.names and "message_log_time" in rb.schema.names:
            rel = rb.column("time").to_numpy().astype("timedelta64[ns]").astype(np.int64)
            ab = rb.column("message_log_time").to_numpy().astype("datetime64[ns]").astype(np.int64)
            seen[ch.entity_path] = (rel, ab)
    assert "/position/q1" in seen and "/robot/tip" in seen
    for rel, ab in seen.values():
        np.testing.assert_array_equal(ab - rel, staircase.t0_ns)  # the same instants, absolute
    lanes = [p for p in {ch.entity_path for ch in RrdReader(str(out)).stream()} if p.startswith("/verdicts/")]
    assert lanes and all("\\" not in p for p in lanes) and any(p.endswith("-on-lines.pressure") for p in lanes)
    tips = {ch.entity_path for ch in RrdReader(str(out)).stream()}
    assert {"/robot/tip_label", "/robot/pivot_label"} <= tips
