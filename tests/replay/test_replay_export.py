"""Run -> .rrd export, read back with Rerun's own tooling: entities, row counts, values."""

from __future__ import annotations

import numpy as np
import pytest

from mrlab.replay import BLUEPRINT_VERSION, ExportOptions, export_comparison, export_rrd
from mrlab.signals import RunSignals
from tests.replay.replay_helpers import rerun_cli, rrd_column, rrd_rows, rrd_static, staircase_signals, with_events

N = 12_000  # staircase_signals(): 12 s at 1 kHz


@pytest.fixture
def exported(tmp_path, staircase):
    return export_rrd(staircase, tmp_path / "run.rrd", kind="staircase", recording_id="run-test",
                      blueprint_version=BLUEPRINT_VERSION)


def test_every_sample_stream_has_one_row_per_sample(exported):
    temporal, static = rrd_rows(exported)
    for entity in ("/position/q1", "/position/q2", "/pressure/lines", "/needle/angle", "/error/transmission"):
        assert temporal[entity] == N, entity
    # series styling is static, once per entity
    assert static["/position/q1"] == 1
    # the run has no z, setpoints or forces: nothing invented for them
    for absent in ("/position/z", "/pressure/setpoint", "/force/needle"):
        assert temporal[absent] == 0 and static[absent] == 0, absent


def test_values_and_time_round_trip(exported, staircase):
    t, v = rrd_column(exported, "/position/q1", "Scalars:scalars")
    ts, vs = staircase.signal("slave_q1")
    np.testing.assert_allclose(t, ts, rtol=0, atol=1e-9)  # ns timeline: exact to 1 ns
    v = np.asarray(v)
    assert v.shape == (N, 2)  # one entity per axis: slave and human master columns (no motor here)
    np.testing.assert_allclose(v[:, 0], vs * 1e3, rtol=1e-12)  # plotted in mm
    np.testing.assert_allclose(v[:, 1], staircase.signal("master_q1")[1] * 1e3, rtol=1e-12)
    names = rrd_static(exported, "/position/q1", "SeriesLines:names")
    assert names == [["slave q1 [mm]", "human master q1 [mm]"]]
    _, p = rrd_column(exported, "/pressure/lines", "Scalars:scalars")
    assert np.shape(p) == (N, 3)  # one entity, three columns (line1..3)
    _, e = rrd_column(exported, "/error/transmission", "Scalars:scalars")
    ms = staircase.signal("master_q1")[1]
    e = np.asarray(e)
    assert e.shape == (N, 2)  # q1 and q2 (no z in this run)
    np.testing.assert_allclose(e[:, 0], (0.95 * ms - ms) * 1e3, atol=1e-9)  # slave - master, mm
    np.testing.assert_allclose(e[:, 1], (-0.95 * ms + ms) * 1e3, atol=1e-9)


def test_decimated_parts_are_50hz(exported):
    temporal, _ = rrd_rows(exported)
    # 12 s at 50 Hz = 600 rows: 3D robot, its FK angles, and the XY cursors
    for entity in ("/robot/links", "/robot/tip", "/robot/pivot", "/needle/angle_fk", "/xy/q1/now", "/xy/q2/now"):
        assert temporal[entity] == 600, entity


def test_xy_fit_line_matches_transmission_gain(exported):
    from rerun.chunk import RrdReader

    for ch in RrdReader(str(exported)).stream():
        if ch.entity_path == "/xy/q1/fit":
            rb = ch.to_record_batch()
            strip = rb.column("LineStrips2D:strips").to_pylist()[0][0]
            (x0, y0), (x1, y1) = strip
            slope = (-y1 + y0) / (x1 - x0)  # y is drawn negated (2D views grow downwards)
            assert slope == pytest.approx(0.95, rel=1e-6)  # points are stored as float32
            assert rb.column("LineStrips2D:labels").to_pylist()[0] == ["slope 0.950"]
            return
    pytest.fail("no /xy/q1/fit entity")


def test_verdicts_as_windows_and_log(exported):
    t, states = rrd_column(exported, "/verdicts/motion_transmission.dead_zone", "StateChange:state")
    np.testing.assert_allclose(t, [2.0, 8.0])
    assert states == [["fail"], []]  # fail over its window, then cleared (an empty state)
    t, text = rrd_column(exported, "/log/verdicts", "TextLog:text")
    np.testing.assert_allclose(t, [1.0, 2.0])  # at the window starts, in order
    assert text[0][0].startswith("PASS motion_transmission.correlation [A1]")
    assert "FAIL" in text[1][0] and "too wide" in text[1][0]
    _, levels = rrd_column(exported, "/log/verdicts", "TextLog:level")
    assert levels == [["INFO"], ["ERROR"]]
    t, _ = rrd_column(exported, "/log/events", "TextLog:text")
    np.testing.assert_allclose(t, [0.5])


def test_controller_states_only_at_changes(exported):
    t, states = rrd_column(exported, "/controller/mode", "StateChange:state")
    np.testing.assert_allclose(t, [0.0, 6.0])
    assert states == [["manual"], ["digital"]]


def test_blueprint_is_embedded_and_file_verifies(exported):
    temporal, static = rrd_rows(exported, store="blueprint")
    assert static["/viewport"] + temporal["/viewport"] >= 1  # the kind's dashboard travels with the data
    res = rerun_cli("rrd", "verify", str(exported))
    assert res.returncode == 0, res.stderr
    stats = rerun_cli("rrd", "stats", str(exported))
    assert stats.returncode == 0 and "/position/q1" in stats.stdout


def test_missing_master_gives_no_error_series_and_a_note(tmp_path):
    t = np.arange(1000) / 1000.0
    run = RunSignals.from_flat(t, {"slave_q1": 0.01 * t, "line1": 0 * t})
    out = export_rrd(run, tmp_path / "x.rrd", kind="free", recording_id="r")
    temporal, static = rrd_rows(out)
    assert temporal["/position/q1"] == 1000
    assert temporal["/error/transmission"] == 0 and static["/xy/q1/samples"] == 0
    (doc,) = rrd_static(out, "/log/replay", "TextDocument:text")
    assert "no slave q1 and q2" in doc[0]


def test_comparison_puts_both_runs_under_their_labels(tmp_path):
    bench = with_events(staircase_signals(duration_s=4.0))
    sim = staircase_signals(duration_s=3.0, gain=1.0)
    out = export_comparison([("bench", bench), ("sim", sim)], tmp_path / "cmp.rrd", "staircase")
    temporal, _ = rrd_rows(out)
    assert temporal["/bench/position/q1"] == 4000
    assert temporal["/sim/position/q1"] == 3000
    assert temporal["/bench/verdicts/motion_transmission.dead_zone"] == 2
    assert temporal["/sim/xy/q1/now"] == 150  # 3 s at 50 Hz
    b_temporal, b_static = rrd_rows(out, store="blueprint")
    assert sum(b_static.values()) + sum(b_temporal.values()) > 0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"kind": "nope", "recording_id": "r"}, "unknown experiment kind"),
        ({"kind": "staircase", "recording_id": ""}, "recording_id"),
        ({"kind": "staircase", "recording_id": "r", "blueprint_version": "0"}, "blueprint_version"),
    ],
)
def test_export_refuses_bad_arguments(tmp_path, staircase, kwargs, match):
    with pytest.raises(ValueError, match=match):
        export_rrd(staircase, tmp_path / "bad.rrd", **kwargs)
    assert not list(tmp_path.iterdir())  # nothing half-written left behind


def test_comparison_refuses_bad_labels(tmp_path, staircase):
    with pytest.raises(ValueError, match="at least two"):
        export_comparison([("a", staircase)], tmp_path / "c.rrd", "staircase")
    with pytest.raises(ValueError, match="distinct"):
        export_comparison([("a", staircase), ("a", staircase)], tmp_path / "c.rrd", "staircase")
    with pytest.raises(ValueError, match="plain entity path part"):
        export_comparison([("a/b", staircase), ("c", staircase)], tmp_path / "c.rrd", "staircase")


def test_pose_rate_option(tmp_path, staircase):
    out = export_rrd(staircase, tmp_path / "r.rrd", kind="staircase", recording_id="r",
                     options=ExportOptions(pose_rate_hz=10.0))
    temporal, _ = rrd_rows(out)
    assert temporal["/robot/tip"] == 120  # 12 s at 10 Hz


def test_a_run_file_exports_block_by_block_as_the_whole_run_does(tmp_path):
    """150 s of a run file go out in three one-minute blocks: the same rows per sample
    entity as the in-memory export, the fit over the whole run, events once."""
    from mrlab.replay import export_run_file
    from mrlab.store.runfile import load_run
    from tests.replay.replay_helpers import write_run_mcap

    mcap = write_run_mcap(tmp_path / "run.mcap", with_events(staircase_signals(duration_s=150.0)))
    whole = export_rrd(load_run(mcap), tmp_path / "whole.rrd", kind="staircase", recording_id="w")
    blocks = export_run_file(mcap, tmp_path / "blocks.rrd", kind="staircase", recording_id="b")
    (tw, _), (tb, _) = rrd_rows(whole), rrd_rows(blocks)
    for entity in ("/position/q1", "/position/q2", "/pressure/lines", "/needle/angle", "/error/transmission",
                   "/log/events", "/log/verdicts"):
        assert tb[entity] == tw[entity] > 0, entity
    assert abs(tb["/xy/q1/now"] - tw["/xy/q1/now"]) <= 3  # cursor decimated per block: edges may differ
    assert abs(tb["/robot/tip"] - tw["/robot/tip"]) <= 3
    import re

    def notes(path):  # the intercept is 0 to round-off: its last digits differ
        text = rrd_static(path, "/log/replay", "TextDocument:text")[0][0]
        return re.sub(r"x [+-] [0-9.e+-]+ mm", "x + c mm", text)

    assert notes(blocks) == notes(whole)  # one fit over the whole run, each note once
    assert notes(blocks).count("3D robot") == 1 and "n 150000" in notes(blocks)


def test_xy_cloud_fit_over_blocks_is_the_fit_over_all_samples():
    from mrlab.replay.series import XYCloud, line_fit

    rng = np.random.default_rng(3)
    t = np.arange(30_000) / 1000.0
    x = 1e3 + 20 * np.sin(t)  # far from zero: the running sums must keep their precision
    y = 0.95 * x - 3.0 + rng.normal(0, 0.05, x.size)
    y[100] = np.nan
    cloud = XYCloud(max_points=500, rate_hz=50.0)
    for lo in range(0, x.size, 7_000):
        cloud.add(t[lo:lo + 7_000], x[lo:lo + 7_000], y[lo:lo + 7_000])
    ref, got = line_fit(x, y), cloud.fit()
    assert got.n == ref.n == x.size - 1
    assert got.slope == pytest.approx(ref.slope, rel=1e-9) and got.intercept == pytest.approx(ref.intercept, rel=1e-9)
    assert got.r2 == pytest.approx(ref.r2, rel=1e-9)
    assert len(cloud.points()) <= 500 and cloud.lo == pytest.approx(np.nanmin([x.min(), np.nanmin(y)]))
    assert abs(len(cloud.cursor()) - 30 * 50) <= 5
    flat = XYCloud(100, 50.0)
    flat.add(t[:10], np.ones(10), np.arange(10.0))
    assert flat.fit() is None
