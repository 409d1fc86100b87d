"""Upload a bench log over REST, then list, show, download and read it back."""

from __future__ import annotations

import io

import numpy as np
from mcap.reader import make_reader

from tests.helpers import bench_csv, bench_frame


def upload(client, headers, data: bytes, filename="run.csv", **fields):
    fields.setdefault("rig", "bench-a")
    return client.post("/api/v1/runs", headers=headers, files={"file": (filename, data, "text/csv")}, data=fields)


def test_health_needs_no_token(client):
    r = client.get("/health")
    assert r.status_code == 200 and r.json()["status"] == "ok"


def test_upload_list_show_and_read_back_a_window(client, tokens):
    df = bench_frame(3000)
    r = upload(client, tokens["rig"], df.to_csv(index=False).encode(), kind="trapezoid", tubing_length_ft="40",
               tags="nightly,rig-a", clock_epoch="2026-12-01T10:00:00Z")
    assert r.status_code == 201, r.text
    body = r.json()
    run = body["run"]
    assert body["created"] is True
    assert run["rig"] == "bench-a" and run["kind"] == "trapezoid"
    assert abs(run["tubing_length_m"] - 40 * 0.3048) < 1e-9
    assert run["tags"] == ["nightly", "rig-a"]
    topics = {c["topic"]: c for c in run["channels"]}
    assert set(topics) == {"/master/human/actuators", "/slave/actuators", "/lines/pressure", "/needle/load"}
    assert all(c["message_count"] == 3000 for c in topics.values())
    assert abs(run["duration_s"] - 2.999) < 1e-9

    listed = client.get("/api/v1/runs", headers=tokens["reader"], params={"rig": "bench-a", "tag": "nightly"}).json()
    assert listed["total"] == 1 and listed["items"][0]["id"] == run["id"]
    assert client.get("/api/v1/runs", headers=tokens["reader"], params={"rig": "other"}).json()["total"] == 0

    w = client.get(f"/api/v1/runs/{run['id']}/topics/slave/actuators", headers=tokens["reader"],
                   params={"start": 1.0, "end": 1.5}).json()
    assert w["count"] == 500
    np.testing.assert_allclose(w["t_s"][0], 1.0, atol=1e-9)
    expected = df["slave_q1_mm"].to_numpy()[1000:1500] * 1e-3
    np.testing.assert_allclose(w["columns"]["q1_m"], expected, rtol=0, atol=1e-15)

    dec = client.get(f"/api/v1/runs/{run['id']}/topics/lines/pressure", headers=tokens["reader"],
                     params={"max_points": 100}).json()
    assert dec["count"] <= 100 and dec["total"] == 3000 and dec["decimation"] == "minmax"

    csv = client.get(f"/api/v1/runs/{run['id']}/topics/needle/load", headers=tokens["reader"],
                     params={"format": "csv", "end": 0.01})
    assert csv.status_code == 200 and csv.text.splitlines()[0] == "t_s,force_n"  # the log had no deflection: none invented
    assert len(csv.text.splitlines()) == 11


def test_mcap_download_opens_with_the_mcap_reader_and_supports_range(client, tokens):
    run = upload(client, tokens["rig"], bench_csv(1500)).json()["run"]
    r = client.get(f"/api/v1/runs/{run['id']}/mcap", headers=tokens["reader"])
    assert r.status_code == 200
    reader = make_reader(io.BytesIO(r.content))
    summary = reader.get_summary()
    assert sum(summary.statistics.channel_message_counts.values()) == 4 * 1500
    part = client.get(f"/api/v1/runs/{run['id']}/mcap", headers={**tokens["reader"], "Range": "bytes=0-7"})
    assert part.status_code == 206 and part.content == b"\x89MCAP0\r\n"


def test_same_file_twice_gives_the_same_run(client, tokens, services):
    data = bench_csv(500)
    first = upload(client, tokens["rig"], data).json()
    second = upload(client, tokens["rig"], data, filename="again.csv")
    assert second.status_code == 200
    assert second.json()["created"] is False and second.json()["run"]["id"] == first["run"]["id"]
    assert client.get("/api/v1/runs", headers=tokens["reader"]).json()["total"] == 1
    assert len([p for p in (services.settings.data_dir / "runs").iterdir() if p.is_file()]) == 1


def test_routes_need_a_token_with_the_right_scope(client, tokens):
    assert client.get("/api/v1/runs").status_code == 401
    assert client.get("/api/v1/runs", headers={"Authorization": "Bearer mrlab_nope_nope"}).status_code == 401
    r = upload(client, tokens["reader"], bench_csv(10))
    assert r.status_code == 403 and r.headers["content-type"].startswith("application/problem+json")
    assert "upload" in r.json()["detail"]
    assert client.get("/api/v1/runs", headers=tokens["driver"]).status_code == 403


def test_admin_creates_and_revokes_tokens(client, tokens):
    r = client.post("/api/v1/tokens", headers=tokens["admin"], json={"name": "rig-b", "scopes": ["read", "upload"]})
    assert r.status_code == 201
    bearer = r.json()["token"]
    h = {"Authorization": f"Bearer {bearer}"}
    assert client.get("/api/v1/runs", headers=h).status_code == 200
    assert client.delete(f"/api/v1/tokens/{r.json()['id']}", headers=tokens["admin"]).status_code == 204
    assert client.get("/api/v1/runs", headers=h).status_code == 401
    assert client.post("/api/v1/tokens", headers=tokens["rig"], json={"name": "x", "scopes": ["read"]}).status_code == 403
    bad = client.post("/api/v1/tokens", headers=tokens["admin"], json={"name": "x", "scopes": ["fly"]})
    assert bad.status_code == 422 and bad.json()["field"] == "scopes"


def test_large_upload_ingests_as_a_background_job(client, tokens, services):
    services.settings.background_ingest_bytes = 10_000
    r = upload(client, tokens["rig"], bench_csv(2000))
    assert r.status_code == 202, r.text
    job_url = r.headers["location"]
    import time

    for _ in range(200):
        job = client.get(job_url, headers=tokens["reader"]).json()
        if job["status"] in ("done", "failed"):
            break
        time.sleep(0.05)
    assert job["status"] == "done", job
    assert client.get(f"/api/v1/runs/{job['run_id']}", headers=tokens["reader"]).status_code == 200
