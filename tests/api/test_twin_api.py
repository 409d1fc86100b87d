"""REST: twin fits and reproductions as jobs (202 + Location, result when done), the
refusals (unknown run 404, bad parameters 422 naming the field, no token 401)."""

from __future__ import annotations

import time


def _wait(client, url, headers, timeout_s=300):
    t0 = time.time()
    while time.time() - t0 < timeout_s:
        r = client.get(url, headers=headers)
        assert r.status_code == 200, r.text
        if r.json()["job"]["status"] in ("done", "failed"):
            return r.json()
        time.sleep(0.5)
    raise AssertionError(f"{url} did not finish")


def _roots(client, url, headers, tmp_path) -> set[str]:
    """The top-level entity paths of the recording a replay URL serves."""
    from rerun.chunk import RrdReader

    r = client.get(url, headers=headers)
    assert r.status_code == 200, r.text
    out = tmp_path / "rec.rrd"
    out.write_bytes(r.content)
    reader = RrdReader(str(out))
    return {ch.entity_path.strip("/").split("/")[0] for e in reader.recordings() for ch in reader.stream(store=e)}


def test_fit_job(client, tokens, services, tmp_path):
    run_id = services.simulate("trapezoid", seed=2).run_id
    r = client.post(f"/api/v1/runs/{run_id}/fit", headers=tokens["rig"])
    assert r.status_code == 202, r.text
    out = _wait(client, r.headers["Location"], tokens["reader"])
    assert out["job"]["status"] == "done", out
    twin = out["result"]["twin_run_id"]
    got = client.get(f"/api/v1/runs/{twin}", headers=tokens["reader"])
    assert got.status_code == 200 and got.json()["simulated"] is True
    # the twin's replay: real run, twin and their difference in one recording; the real run's own is itself only
    assert {"real", "twin", "difference"} <= _roots(client, f"/api/v1/runs/{twin}/rrd", tokens["reader"], tmp_path)
    assert "difference" not in _roots(client, f"/api/v1/runs/{run_id}/rrd", tokens["reader"], tmp_path)
    assert client.post("/api/v1/runs/run_nope/fit", headers=tokens["rig"]).status_code == 404
    assert client.post(f"/api/v1/runs/{run_id}/fit").status_code == 401
    assert client.post(f"/api/v1/runs/{run_id}/fit", headers=tokens["reader"]).status_code == 403


def test_reproduction_job(client, tokens):
    body = {"n_draws": 1, "lengths_ft": [40], "protocols": ["chirp"]}
    r = client.post("/api/v1/reproductions", json=body, headers=tokens["rig"])
    assert r.status_code == 202, r.text
    out = _wait(client, r.headers["Location"], tokens["reader"])
    assert out["job"]["status"] == "done", out
    rows = {x["check_id"]: x for x in out["result"]["figures"]}
    assert rows["frequency_response.delay"]["simulated"]["n"] == 1
    page = client.get(r.headers["Location"] + "?format=html", headers=tokens["reader"])
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    bad = client.post("/api/v1/reproductions", json={"lengths_ft": [20]}, headers=tokens["rig"])
    assert bad.status_code == 422 and "lengths_ft" in bad.text
    bad = client.post("/api/v1/reproductions", json={"protocols": ["nope"]}, headers=tokens["rig"])
    assert bad.status_code == 422 and "protocols" in bad.text
    assert client.get("/api/v1/reproductions/job_nope", headers=tokens["reader"]).status_code == 404
