"""Replay routes: a validated run as an .rrd with its verdicts, its blueprint, a
comparison of two runs, and the viewer page opened from a browser with ?token=."""

from __future__ import annotations

from mrlab.replay import entities as E
from tests.replay.replay_helpers import rrd_rows


def _simulate(client, tokens, protocol: str, seed: int) -> str:
    r = client.post("/api/v1/simulations", headers=tokens["rig"],
                    json={"protocol": protocol, "tubing_length_ft": 30, "seed": seed})
    assert r.status_code == 201, r.text
    return r.json()["run"]["id"]


def test_rrd_of_a_validated_run_holds_its_signals_and_verdicts(auto_client, tokens, tmp_path):
    run_id = _simulate(auto_client, tokens, "virtual_fixture", 1)
    r = auto_client.get(f"/api/v1/runs/{run_id}/rrd", headers=tokens["reader"])
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "application/x-rerun-rrd"
    out = tmp_path / "run.rrd"
    out.write_bytes(r.content)
    temporal, _ = rrd_rows(out)
    assert temporal[f"/{E.PRESSURE}"] > 1000
    assert temporal[f"/{E.VERDICT_LOG}"] >= 1  # the sidecar verdicts of the auto-validation
    assert any(e.startswith(f"/{E.VERDICT_WINDOWS}/") for e in temporal)
    cached = sorted((auto_client.app.state.services.settings.data_dir / "cache" / "rrd").glob(f"{run_id}.*.rrd"))
    assert len(cached) == 1
    again = auto_client.get(f"/api/v1/runs/{run_id}/rrd", headers=tokens["reader"])
    assert again.content == r.content  # served from the cache


def test_revalidation_rebuilds_the_cached_rrd(auto_client, tokens):
    run_id = _simulate(auto_client, tokens, "staircase", 2)
    cache = auto_client.app.state.services.settings.data_dir / "cache" / "rrd"
    assert auto_client.get(f"/api/v1/runs/{run_id}/rrd", headers=tokens["reader"]).status_code == 200
    first = {p.name for p in cache.glob(f"{run_id}.*.rrd")}
    sidecar = auto_client.app.state.services.store.runs_dir / f"{run_id}.verdicts.mcap"
    sidecar.write_bytes(sidecar.read_bytes())  # a new validation rewrites the sidecar
    import os

    st = sidecar.stat()
    os.utime(sidecar, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    assert auto_client.get(f"/api/v1/runs/{run_id}/rrd", headers=tokens["reader"]).status_code == 200
    second = {p.name for p in cache.glob(f"{run_id}.*.rrd")}
    assert len(second) == 1 and second != first  # the stale file is gone


def test_two_runs_in_one_recording(auto_client, tokens, tmp_path):
    a = _simulate(auto_client, tokens, "staircase", 3)
    b = _simulate(auto_client, tokens, "staircase", 4)
    r = auto_client.get(f"/api/v1/runs/{a}/rrd", params={"compare": b}, headers=tokens["reader"])
    assert r.status_code == 200, r.text
    out = tmp_path / "cmp.rrd"
    out.write_bytes(r.content)
    temporal, _ = rrd_rows(out)
    assert any(e.startswith(f"/{a}/") for e in temporal) and any(e.startswith(f"/{b}/") for e in temporal)
    assert auto_client.get(f"/api/v1/runs/{a}/rrd", params={"compare": "nope"},
                           headers=tokens["reader"]).status_code == 404
    same = auto_client.get(f"/api/v1/runs/{a}/rrd", params={"compare": a}, headers=tokens["reader"])
    assert same.status_code == 422 and same.json()["field"] == "compare"


def test_blueprint_of_the_runs_kind(auto_client, tokens):
    run_id = _simulate(auto_client, tokens, "chirp", 5)
    r = auto_client.get(f"/api/v1/runs/{run_id}/blueprint.rbl", headers=tokens["reader"])
    assert r.status_code == 200 and len(r.content) > 100
    assert 'filename="chirp.rbl"' in r.headers["content-disposition"]
    r = auto_client.get(f"/api/v1/runs/{run_id}/blueprint.rbl", params={"kind": "mr_scan"}, headers=tokens["reader"])
    assert r.status_code == 200 and 'filename="mr_scan.rbl"' in r.headers["content-disposition"]
    bad = auto_client.get(f"/api/v1/runs/{run_id}/blueprint.rbl", params={"kind": "juggle"}, headers=tokens["reader"])
    assert bad.status_code == 422 and bad.headers["content-type"].startswith("application/problem+json")


def test_viewer_page_login_by_query_token_sets_a_cookie(auto_client, tokens):
    run_id = _simulate(auto_client, tokens, "staircase", 6)
    bearer = tokens["reader"]["Authorization"].split()[1]
    assert auto_client.get(f"/api/v1/runs/{run_id}/viewer").status_code == 401
    r = auto_client.get(f"/api/v1/runs/{run_id}/viewer", params={"token": bearer}, follow_redirects=False)
    assert r.status_code == 303 and "token=" not in r.headers["location"]
    cookie = r.headers["set-cookie"]
    assert "HttpOnly" in cookie and "SameSite=strict" in cookie.replace("Strict", "strict")
    page = auto_client.get(r.headers["location"])  # the client keeps the cookie, like a browser
    assert page.status_code == 200 and f"/api/v1/runs/{run_id}/recording.rrd" in page.text
    assert auto_client.get(f"/api/v1/runs/{run_id}/recording.rrd").status_code == 200  # the page's fetch
    # the cookie never authorises a write (no cross-site requests)
    assert auto_client.post("/api/v1/simulations", json={"protocol": "chirp"}).status_code == 401
    auto_client.cookies.clear()
    assert auto_client.get(f"/api/v1/runs/{run_id}/viewer", params={"token": "mrlab_x_y"},
                           follow_redirects=False).status_code == 401
    driver = tokens["driver"]["Authorization"].split()[1]
    assert auto_client.get(f"/api/v1/runs/{run_id}/viewer", params={"token": driver},
                           follow_redirects=False).status_code == 403


def test_viewer_assets_need_a_token_and_name_only_viewer_files(client, tokens):
    assert client.get("/viewer/assets/re_viewer.js").status_code == 401
    r = client.get("/viewer/assets/../catalog.sqlite", headers=tokens["reader"])
    assert r.status_code == 404
    r = client.get("/viewer/assets/secrets.txt", headers=tokens["reader"])
    assert r.status_code == 404 and r.headers["content-type"].startswith("application/problem+json")


def test_unknown_run_is_404(client, tokens):
    for path in ("rrd", "blueprint.rbl", "viewer"):
        r = client.get(f"/api/v1/runs/nope/{path}", headers=tokens["reader"])
        assert r.status_code == 404, (path, r.text)


def test_the_pages_ticket_opens_only_its_recording_while_the_token_lives(auto_client, tokens, services):
    import re

    from mrlab.store.catalog.tokens import create_token, revoke_token

    a = _simulate(auto_client, tokens, "staircase", 7)
    b = _simulate(auto_client, tokens, "staircase", 8)
    bearer, row = create_token(services.catalog, "pi", ["read"])
    page = auto_client.get(f"/api/v1/runs/{a}/viewer", headers={"Authorization": f"Bearer {bearer}"})
    ticket = re.search(r"ticket=([A-Za-z0-9_.=-]+)", page.text).group(1)
    assert bearer not in page.text
    assert auto_client.get(f"/api/v1/runs/{a}/recording.rrd", params={"ticket": ticket}).status_code == 200
    assert auto_client.get(f"/api/v1/runs/{b}/recording.rrd", params={"ticket": ticket}).status_code == 401
    assert auto_client.get(f"/api/v1/runs/{a}/recording.rrd", params={"ticket": ticket, "compare": b}).status_code == 401
    revoke_token(services.catalog, row.id)
    assert auto_client.get(f"/api/v1/runs/{a}/recording.rrd", params={"ticket": ticket}).status_code == 401
