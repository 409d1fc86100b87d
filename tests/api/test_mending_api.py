"""Mending a run over REST: PATCH /api/v1/runs/{id} (audited, re-validating), the audit
trail, bad values as problem details naming the field, re-uploads that warn per ignored
field, and the metadata round trip form -> RunMeta -> catalog -> GET."""

from __future__ import annotations

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mrlab.runmeta import BY_KEY
from mrlab.units import FT_M
from tests.api.test_runs_api import upload
from tests.helpers import bench_csv


def _patch(client, headers, run_id, body):
    return client.patch(f"/api/v1/runs/{run_id}", headers=headers, json=body)


def test_upload_accepts_every_field_a_check_reads(client, tokens):
    r = upload(client, tokens["rig"], bench_csv(300), kind="angle_compensation", angle_feedback_on_s="12.5",
               baseline_run="run_other", configuration="bedside", tubing_length_ft="30")
    assert r.status_code == 201, r.text
    meta = r.json()["run"]["metadata"]
    assert meta["angle_feedback_on_s"] == "12.5" and meta["baseline_run"] == "run_other"
    assert meta["configuration"] == "bedside" and math.isclose(float(meta["tubing_length_m"]), 30 * FT_M)


def test_bad_form_values_are_problems_naming_the_field(client, tokens):
    for field, value in (("angle_feedback_on_s", "soon"), ("kind", "chrip"), ("tubing_length_ft", "-2"),
                         ("colour", "red")):
        r = upload(client, tokens["rig"], bench_csv(100), **{field: value})
        assert r.status_code == 422, r.text
        body = r.json()
        assert r.headers["content-type"].startswith("application/problem+json")
        assert body["field"] == field and field in body["detail"], body


def test_patch_changes_fields_audits_them_and_revalidates(auto_client, tokens):
    client = auto_client
    run = upload(client, tokens["rig"], bench_csv(2000), kind="staircase", tags="nightly").json()["run"]
    first = client.get(f"/api/v1/runs/{run['id']}/verdicts", headers=tokens["reader"]).json()["latest"]
    assert first["kind"] == "staircase"

    r = _patch(client, tokens["rig"], run["id"], {"kind": "free", "tubing_length_ft": 40, "angle_feedback_on_s": 3.0,
                                                  "add_tags": ["reviewed"], "remove_tags": ["nightly"]})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["run"]["kind"] == "free" and not body["run"]["kind_detected"]
    assert math.isclose(body["run"]["tubing_length_m"], 40 * FT_M) and body["run"]["tags"] == ["reviewed"]
    changed = {c["field"]: c for c in body["changes"]}
    assert set(changed) == {"kind", "tubing_length_m", "angle_feedback_on_s", "tags"}
    assert changed["kind"]["old"] == "staircase" and changed["kind"]["new"] == "free"
    assert changed["tags"] == {**changed["tags"], "old": "nightly", "new": "reviewed", "who": "rig"}
    assert body["validation"]["kind"] == "free" and body["warnings"] == []

    # the latest verdicts reflect the mended kind, and asking again is a cache hit of the new one
    latest = client.get(f"/api/v1/runs/{run['id']}/verdicts", headers=tokens["reader"]).json()
    assert latest["latest"]["kind"] == "free" and len(latest["history"]) == 2
    assert {v["check_id"] for v in latest["latest"]["verdicts"]} != {v["check_id"] for v in first["verdicts"]}
    again = client.post(f"/api/v1/runs/{run['id']}/validate", headers=tokens["rig"]).json()
    assert again["cached"] is True and again["id"] == latest["latest"]["id"]

    audit = client.get(f"/api/v1/runs/{run['id']}/audit", headers=tokens["reader"]).json()
    assert [a["field"] for a in audit["items"]] == ["kind", "tubing_length_m", "angle_feedback_on_s", "tags"]
    assert all(a["who"] == "rig" and a["at"] for a in audit["items"])

    # the same values again change nothing and re-validate nothing
    same = _patch(client, tokens["admin"], run["id"], {"kind": "free", "tubing_length_m": 40 * FT_M}).json()
    assert same["changes"] == [] and same["validation"] is None
    # a note does not bear on verdicts: audited, no new validation
    note = _patch(client, tokens["admin"], run["id"], {"notes": "line re-measured"}).json()
    assert [c["who"] for c in note["changes"]] == ["admin"] and note["validation"] is None
    hist = client.get(f"/api/v1/runs/{run['id']}/verdicts", headers=tokens["reader"]).json()["history"]
    assert len(hist) == 2
    # clearing the kind lets it be recognised from the signals again
    cleared = _patch(client, tokens["rig"], run["id"], {"kind": None}).json()
    assert cleared["changes"][0]["new"] is None and cleared["validation"]["kind_detected"] is True


def test_mended_line_length_overrides_the_file_and_changes_the_n3_rule(auto_client, tokens, services):
    """The simulator writes the line length into the run file; the mended one in the
    catalog wins, so N3 is judged by the short-line rule after the edit."""
    client = auto_client
    r = client.post("/api/v1/simulations", headers=tokens["rig"],
                    json={"protocol": "insertion_force", "tubing_length_ft": 40, "seed": 3})
    assert r.status_code in (200, 201, 202), r.text
    run_id = r.json()["id"] if "id" in r.json() else r.json()["run"]["id"]

    def judged():
        v = client.get(f"/api/v1/runs/{run_id}/verdicts", headers=tokens["reader"]).json()["latest"]["verdicts"]
        return {x["check_id"].rsplit(".", 1)[-1]: x for x in v if "transparency_push" in x["check_id"]}

    before = judged()
    assert before["transparency_push_long_line"]["status"] != "inconclusive"
    assert before["transparency_push_long_line"]["details"]["tubing_length_m"] == 40 * FT_M
    body = _patch(client, tokens["rig"], run_id, {"tubing_length_ft": 15}).json()
    assert body["validation"] is not None
    after = judged()
    assert math.isclose(after["transparency_push"]["details"]["tubing_length_m"], 15 * FT_M)
    assert after["transparency_push"]["status"] != "inconclusive"


def test_patch_refuses_bad_values_naming_the_field(client, tokens):
    run = upload(client, tokens["rig"], bench_csv(300)).json()["run"]
    for body, field in (({"kind": "chrip"}, "kind"), ({"tubing_length_m": -1}, "tubing_length_m"),
                        ({"tubing_length_ft": "far"}, "tubing_length_ft"), ({"angle_feedback_on_s": "nan"}, "angle_feedback_on_s"),
                        ({"baseline_run": "run_missing"}, "baseline_run"), ({"baseline_run": run["id"]}, "baseline_run"),
                        ({"clock_epoch_ns": 5}, "clock_epoch_ns"), ({"colour": "red"}, "colour"),
                        ({"rig": None}, "rig"), ({"add_tags": "x" * 65}, "add_tags"),
                        ({"tubing_length_m": 3, "tubing_length_ft": 40}, "tubing_length_ft")):
        r = _patch(client, tokens["rig"], run["id"], body)
        assert r.status_code == 422, (body, r.text)
        assert r.json()["field"] == field and r.headers["content-type"].startswith("application/problem+json"), r.json()
    assert _patch(client, tokens["rig"], run["id"], {}).status_code == 422
    assert client.get(f"/api/v1/runs/{run['id']}/audit", headers=tokens["reader"]).json()["items"] == []


def test_patch_needs_the_upload_scope_and_a_known_run(client, tokens):
    run = upload(client, tokens["rig"], bench_csv(300)).json()["run"]
    assert _patch(client, tokens["reader"], run["id"], {"notes": "x"}).status_code == 403
    assert _patch(client, tokens["driver"], run["id"], {"notes": "x"}).status_code == 403
    assert _patch(client, {}, run["id"], {"notes": "x"}).status_code == 401
    assert _patch(client, tokens["rig"], "run_nope", {"notes": "x"}).status_code == 404
    assert client.get("/api/v1/runs/run_nope/audit", headers=tokens["reader"]).status_code == 404


def test_reupload_with_other_metadata_warns_per_ignored_field(client, tokens):
    data = bench_csv(400)
    first = upload(client, tokens["rig"], data, kind="staircase", tubing_length_ft="40", tags="a").json()["run"]
    same = upload(client, tokens["rig"], data, kind="staircase")
    assert same.status_code == 200 and same.json()["warnings"] == []
    r = upload(client, tokens["rig"], data, kind="chirp", tubing_length_ft="40", angle_feedback_on_s="2",
               clock_epoch="2026-01-01T00:00:00Z")
    body = r.json()
    assert r.status_code == 200 and body["created"] is False and body["run"]["id"] == first["id"]
    assert body["run"]["kind"] == "staircase"
    by_field = {w.split("'")[1]: w for w in body["warnings"]}
    assert set(by_field) == {"kind", "angle_feedback_on_s", "clock_epoch_ns"}, body["warnings"]
    assert "sent 'chirp'" in by_field["kind"] and "has 'staircase'" in by_field["kind"]
    assert f"PATCH /api/v1/runs/{first['id']}" in by_field["kind"] and "mrlab runs edit" in by_field["kind"]
    assert "--feedback-on-s 2.0" in by_field["angle_feedback_on_s"]
    assert "cannot be changed" in by_field["clock_epoch_ns"]


# -- the metadata round trip: form -> RunMeta -> catalog -> GET ---------------------

EDITABLE_STORED = [f for f in BY_KEY.values() if f.input and f.alias_of is None and f.key != "clock_epoch_ns"]


def _form_values():
    word = st.from_regex(r"\A[a-z][a-z0-9_-]{0,11}\Z")
    opt = {
        "kind": st.sampled_from(BY_KEY["kind"].choices),
        "tubing_length_m": st.floats(0.01, 99.0),
        "angle_feedback_on_s": st.floats(0.0, 1e6),
        "baseline_run": word,
        "configuration": st.sampled_from(BY_KEY["configuration"].choices),
        "fluid": word, "operator": word, "notes": st.text(max_size=50).map(str.strip),
        "tags": st.lists(word, max_size=3, unique=True),
    }
    assert set(opt) | {"rig"} == {f.key for f in EDITABLE_STORED}
    return st.fixed_dictionaries({"rig": word}, optional=opt)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(values=_form_values(), n=st.integers(50, 5000))
def test_metadata_round_trip_form_to_get(client, tokens, values, n):
    form = {k: (",".join(v) if isinstance(v, list) else repr(v) if isinstance(v, float) else v)
            for k, v in values.items()}
    r = upload(client, tokens["rig"], bench_csv(n, seed=n), **form)
    if r.status_code == 200:  # hypothesis repeated a row count: same bytes, same run
        return
    assert r.status_code == 201, r.text
    run = client.get(r.headers["Location"], headers=tokens["reader"]).json()
    for key, sent in values.items():
        f = BY_KEY[key]
        got = f.parse(run["metadata"].get(key))
        if sent in ("", []):
            assert got in (None, []), key
            continue
        assert f.same(got, f.parse(sent)), (key, sent, got)
        if f.column:
            assert f.same(run[f.column], f.parse(sent)), key
    assert run["tags"] == sorted(values.get("tags", []))
