"""REST conventions a curl or browser user relies on: offline docs behind the token, the
bearer security scheme, unknown query parameters refused, sorting, ETag/304, HEAD,
Cache-Control, job listing with Retry-After and progress."""

from __future__ import annotations

import io

from mrlab.api.caching import etag_matches
from mrlab.api.routes.jobs import job_response
from mrlab.api.routes.replay import accepts_gzip
from mrlab.ingest.meta import RunMeta
from mrlab.progress import Progress
from tests.helpers import bench_csv


def _upload(client, headers, rig="rig-a", rows=300, **form):
    files = {"file": ("run.csv", io.BytesIO(bench_csv(rows)), "text/csv")}
    r = client.post("/api/v1/runs", headers=headers, files=files, data={"rig": rig, **form})
    assert r.status_code in (200, 201), r.text
    return r.json()["run"]["id"]


def test_docs_are_offline_and_behind_the_read_scope(client, tokens):
    for path in ("/docs", "/redoc", "/openapi.json", "/docs/assets/swagger-ui-bundle.js"):
        assert client.get(path).status_code == 401, path
    page = client.get("/docs", headers=tokens["reader"])
    assert page.status_code == 200 and "/docs/assets/swagger-ui-bundle.js" in page.text
    assert "http://" not in page.text and "https://" not in page.text  # nothing from a CDN
    redoc = client.get("/redoc", headers=tokens["reader"])
    assert redoc.status_code == 200 and "/docs/assets/redoc.standalone.js" in redoc.text and "https://" not in redoc.text
    js = client.get("/docs/assets/swagger-ui-bundle.js", headers=tokens["reader"])
    assert js.status_code == 200 and len(js.content) > 500_000 and js.headers["content-type"].startswith("text/javascript")
    assert client.get("/docs/assets/nope.js", headers=tokens["reader"]).status_code == 404
    bearer = tokens["reader"]["Authorization"].split()[1]
    r = client.get(f"/docs?token={bearer}", follow_redirects=False)  # a browser: cookie, then the page
    assert r.status_code == 303 and "mrlab_session" in r.headers["set-cookie"]
    assert client.get("/openapi.json").status_code == 200  # the cookie now admits it


def test_openapi_declares_bearer_and_problem_details(client, tokens):
    doc = client.get("/openapi.json", headers=tokens["reader"]).json()
    assert doc["components"]["securitySchemes"]["bearer"] == {**doc["components"]["securitySchemes"]["bearer"],
                                                              "type": "http", "scheme": "bearer"}
    assert "HTTPValidationError" not in doc["components"]["schemas"]
    ops = [(p, m, op) for p, item in doc["paths"].items() for m, op in item.items()]
    for path, method, op in ops:
        assert not any(x["name"].lower() == "authorization" for x in op.get("parameters", [])), (method, path)
        assert "422" in op["responses"], (method, path)
        assert op["responses"]["422"]["content"]["application/problem+json"]["schema"]["$ref"].endswith("/Problem")
        if path != "/health":
            assert op.get("security") and "401" in op["responses"], (method, path)
        if "{" in path:
            assert "404" in op["responses"], (method, path)
        if method == "get":
            assert "304" in op["responses"], (method, path)


def test_unknown_query_parameters_are_422(client, tokens):
    r = client.get("/api/v1/runs?rigg=rig-a", headers=tokens["reader"])
    assert r.status_code == 422 and r.json()["field"] == "rigg" and "rig" in r.json()["detail"]
    assert client.get("/health?verbose=1").status_code == 422
    assert client.get("/api/v1/runs?rig=rig-a", headers=tokens["reader"]).status_code == 200


def test_runs_sort(client, tokens):
    for rig, rows in (("b-rig", 300), ("a-rig", 900), ("c-rig", 600)):
        _upload(client, tokens["rig"], rig=rig, rows=rows)
    rigs = lambda q: [x["rig"] for x in client.get(f"/api/v1/runs?{q}", headers=tokens["reader"]).json()["items"]]  # noqa: E731
    assert rigs("sort=rig") == ["a-rig", "b-rig", "c-rig"] and rigs("sort=-rig") == ["c-rig", "b-rig", "a-rig"]
    assert rigs("sort=-duration") == ["a-rig", "c-rig", "b-rig"]
    page = client.get("/api/v1/runs?sort=rig&limit=1", headers=tokens["reader"]).json()
    assert "sort=rig" in page["next"]
    assert client.get("/api/v1/runs?sort=colour", headers=tokens["reader"]).json()["field"] == "sort"


def test_etag_304_head_and_cache_control(client, tokens):
    run_id = _upload(client, tokens["rig"])
    r = client.get(f"/api/v1/runs/{run_id}", headers=tokens["reader"])
    etag = r.headers["etag"]
    assert r.headers["cache-control"] == "private, no-cache"
    again = client.get(f"/api/v1/runs/{run_id}", headers={**tokens["reader"], "If-None-Match": etag})
    assert again.status_code == 304 and again.content == b"" and again.headers["etag"] == etag
    other = client.get(f"/api/v1/runs/{run_id}", headers={**tokens["reader"], "If-None-Match": '"other"'})
    assert other.status_code == 200 and other.json()["id"] == run_id
    head = client.head(f"/api/v1/runs/{run_id}", headers=tokens["reader"])
    assert head.status_code == 200 and head.content == b"" and int(head.headers["content-length"]) == len(r.content)
    mcap = client.get(f"/api/v1/runs/{run_id}/mcap", headers=tokens["reader"])
    assert client.get(f"/api/v1/runs/{run_id}/mcap", headers={**tokens["reader"],
                                                              "If-None-Match": mcap.headers["etag"]}).status_code == 304
    h = client.head(f"/api/v1/runs/{run_id}/mcap", headers=tokens["reader"])
    assert h.status_code == 200 and h.content == b"" and int(h.headers["content-length"]) == len(mcap.content)
    assert client.head("/api/v1/runs/run_nope", headers=tokens["reader"]).status_code == 404
    assert client.get(f"/api/v1/runs/{run_id}").status_code == 401  # no token, no ETag games


def test_etag_and_encoding_helpers():
    assert etag_matches('"a", W/"b"', '"b"') and etag_matches("*", '"x"') and not etag_matches('"a"', '"b"')
    assert accepts_gzip("gzip, deflate, br") and accepts_gzip("br;q=1, gzip;q=0.5") and accepts_gzip("*")
    assert not accepts_gzip("gzip;q=0") and not accepts_gzip("identity") and not accepts_gzip("")


def test_jobs_listing_progress_and_retry_after(client, tokens, services, tmp_path):
    csv = tmp_path / "big.csv"
    csv.write_bytes(bench_csv(400))
    job_id = services.ingest_later(services.ingestor.accept_path(csv), RunMeta(rig="rig-a"))
    listing = client.get("/api/v1/jobs?kind=ingest", headers=tokens["reader"]).json()
    assert job_id in {j["id"] for j in listing["items"]} and listing["total"] >= 1
    assert client.get("/api/v1/jobs?status=exploded", headers=tokens["reader"]).status_code == 422
    job = services.job(job_id)
    job.status = "running"  # as the worker sees it mid-ingest
    services.job_progress[job_id] = Progress("ingest", 2_000, 8_000, "B")
    r = job_response(services, job)
    assert r.headers["retry-after"] == "2"
    import json

    body = json.loads(r.body)
    assert body["progress"] == {"task": "ingest", "done": 2000.0, "total": 8000.0, "unit": "B", "fraction": 0.25}
    job.status = "done"
    assert "retry-after" not in job_response(services, job).headers


def test_every_reply_that_creates_a_run_has_one_shape(client, tokens):
    up = client.post("/api/v1/runs", headers=tokens["rig"],
                     files={"file": ("r.csv", io.BytesIO(bench_csv(200)), "text/csv")}, data={"rig": "rig-a"})
    sim = client.post("/api/v1/simulations", headers=tokens["rig"], json={"protocol": "trapezoid", "rate_hz": 200})
    assert up.status_code == sim.status_code == 201, sim.text
    assert set(up.json()) == set(sim.json()) == {"run", "created", "warnings"}
    assert sim.headers["location"] == f"/api/v1/runs/{sim.json()['run']['id']}"
