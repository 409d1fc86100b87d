"""Renderings of one Report value: SVG trends (band, median, flagged ring), JSON without
NaN, JUnit counts, and format parsing."""

from __future__ import annotations

import json
import math
import re
import xml.etree.ElementTree as ET

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrlab.report.content import Band, Report, RunEntry, Trend, TrendPoint
from mrlab.report.regress import Regression
from mrlab.report.render import parse_formats, to_html, to_json, to_junit
from mrlab.report.svg import trend_svg

DAY = 86_400 * 10**9


def _trend(values, flagged_at=None) -> Trend:
    t = Trend("bench-a", "motion_transmission.dead_zone", "Dead zone (A2)", "m", "mm", 1e3, Band(-math.inf, 2.5e-3, 0.5e-3))
    for i, v in enumerate(values):
        t.points.append(TrendPoint(f"run_{i}", i * DAY, v, "pass", None if i < 3 else 0.8e-3, i == flagged_at))
    return t


def _report(regressions=(), runs=None) -> Report:
    runs = runs if runs is not None else [
        RunEntry("run_0", "bench-a", "staircase", 0, "pass", {"pass": 2, "fail": 0, "inconclusive": 0},
                 {"motion_transmission.dead_zone": "pass", "integrity.jitter": "pass"}),
        RunEntry("run_1", "bench-a", "staircase", DAY, "fail", {"pass": 1, "fail": 1, "inconclusive": 0},
                 {"motion_transmission.dead_zone": "fail", "integrity.jitter": "pass"}, ["motion_transmission.dead_zone"]),
        RunEntry("run_2", "bench-b", None, None, "error", error="FileNotFoundError: gone"),
    ]
    return Report(date="2026-12-07", created_at="2026-12-07T02:00:00+00:00", spec_version="v1", spec_digest="x",
                  since=None, previous_date=None, runs=runs,
                  columns=["integrity.jitter", "motion_transmission.dead_zone"], regressions=list(regressions),
                  newly_failing=[("bench-a", "motion_transmission.dead_zone")], still_failing=[], no_longer_failing=[],
                  trends=[_trend([0.8e-3, 0.82e-3, 3.5e-3], flagged_at=2)],
                  verdict_counts={"pass": 3, "fail": 1, "inconclusive": 0}, n_validated=2, options={})


def test_svg_draws_band_points_and_ring_where_flagged():
    svg = trend_svg(_trend([0.8e-3, 0.82e-3, 0.79e-3, 1.5e-3], flagged_at=3))
    root = ET.fromstring(svg)  # well-formed XML
    ns = "{http://www.w3.org/2000/svg}"
    assert len(root.findall(f".//{ns}circle")) == 4 + 1  # four points and one ring
    band = [r for r in root.iter(f"{ns}rect") if r.get("fill") == "#e8f5e9"]
    assert len(band) == 1 and band[0].find(f"{ns}title").text.endswith("..3 mm (with tolerance)")  # 2.5 + 0.5 mm
    ys = [float(c.get("cy")) for c in root.iter(f"{ns}circle")]
    assert ys[3] < min(ys[:3])  # the larger dead zone plots higher
    assert float(band[0].get("y")) < ys[3]  # the 3 mm band edge is above the 1.5 mm point
    assert "Dead zone (A2) [mm]" in svg


def test_svg_of_an_empty_or_flat_trend_still_renders_and_bad_size_is_refused():
    ET.fromstring(trend_svg(_trend([])))
    ET.fromstring(trend_svg(_trend([1e-3, 1e-3])))
    with pytest.raises(ValueError, match="plot size"):
        trend_svg(_trend([1e-3]), width=50)


def test_json_has_no_nan_and_keeps_the_summary():
    g = Regression("run_1", "bench-a", DAY, "motion_transmission.dead_zone", "out_of_spec", 3.5e-3, float("nan"), "m", "too wide")
    body = json.loads(to_json(_report([g])))
    assert body["regressions"][0]["reference"] is None and body["regression"] is True
    assert body["summary"]["runs"] == {"pass": 1, "fail": 1, "inconclusive": 0, "not_applicable": 0, "error": 1}
    assert body["trends"][0]["band"] == {"lo": None, "hi": 2.5e-3, "tolerance": 0.5e-3}


def test_junit_counts_failures_errors_and_skips():
    g = Regression("run_1", "bench-a", DAY, "motion_transmission.dead_zone", "out_of_spec", 3.5e-3, 3e-3, "m", "too wide")
    root = ET.fromstring(to_junit(_report([g])))
    suites = {s.get("name"): s for s in root}
    assert suites["regressions"].get("failures") == "1"
    a = suites["bench-a"]
    assert (a.get("tests"), a.get("failures"), a.get("errors")) == ("4", "1", "0")
    assert suites["bench-b"].get("errors") == "1"
    clean = ET.fromstring(to_junit(_report([], runs=[])))
    assert [s.get("name") for s in clean] == ["regressions"] and clean[0].get("failures") == "0"


def test_html_shows_summary_regressions_matrix_and_links():
    g = Regression("run_1", "bench-a", DAY, "motion_transmission.dead_zone", "out_of_spec", 3.5e-3, 3e-3, "m", "too wide")
    html = to_html(_report([g]))
    assert "REGRESSION: 1 regression(s), 1 new" in html
    assert "3.5 mm" in html  # key metrics in their display unit
    assert html.index("Regressions") < html.index("Trends per rig") < html.index("Runs against checks")
    assert len(re.findall(r"<td class='fail'>F</td>", html)) == 1
    assert 'href="/api/v1/runs/run_1/viewer"' in html and "FileNotFoundError: gone" in html
    assert "No regression" in to_html(_report([]))


def test_parse_formats():
    assert parse_formats("html, JSON,junit,html") == ("html", "json", "junit")
    with pytest.raises(ValueError, match="format: unknown report format 'pdf'"):
        parse_formats("html,pdf")
    with pytest.raises(ValueError, match="at least one"):
        parse_formats(" , ")


@settings(max_examples=80, deadline=None)
@given(st.lists(st.sampled_from(["html", "json", "junit", "HTML", " json "]), min_size=1, max_size=6))
def test_parse_formats_keeps_first_occurrences_in_order(items):
    got = parse_formats(",".join(items))
    want = list(dict.fromkeys(x.strip().lower() for x in items))
    assert list(got) == want and parse_formats(got) == got  # idempotent


@settings(max_examples=80, deadline=None)
@given(st.dates())
def test_parse_date_round_trip(d):
    from mrlab.report.nightly import parse_date

    assert parse_date(d.isoformat()) == d.isoformat()


def test_parse_date_names_the_parameter():
    from mrlab.errors import InvalidRequest
    from mrlab.report.nightly import parse_date

    with pytest.raises(InvalidRequest, match="date must be a date YYYY-MM-DD"):
        parse_date("13/12/2026")


def test_failures_without_history_are_listed_apart_in_every_format():
    g = Regression("run_1", "bench-a", DAY, "motion_transmission.dead_zone", "no_history", 3.5e-3, 3e-3, "m", "too wide")
    r = _report()
    r.failing_without_history = [g]
    html = to_html(r)
    section = html.split("<h2>Failing without an earlier pass</h2>", 1)[1].split("<h2>", 1)[0]
    assert "run_1" in section and "3.5 mm" in section and "None." not in section
    assert "No regression" in html  # listed apart: not a regression
    body = json.loads(to_json(r))
    assert body["regression"] is False and body["summary"]["n_failing_without_history"] == 1
    assert body["failing_without_history"][0]["kind"] == "no_history"
