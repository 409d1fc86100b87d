"""Hostile uploads through the REST edge: each answers a 4xx problem-details body naming
the field or bound, quickly, leaves no file behind, and a durable job that hits a bound
fails for good (a restart does not resume it); stored error text stays small."""

from __future__ import annotations

import json
import time
import zipfile

import numpy as np
import pytest
from fastapi.testclient import TestClient

from mrlab.api.app import create_app
from mrlab.services import INGEST_ATTEMPTS, Services
from mrlab.settings import Settings
from mrlab.store.catalog.tables import Job
from mrlab.store.catalog.tokens import create_token
from tests.helpers import bench_csv

PROBLEM = "application/problem+json"
MiB = 1 << 20


@pytest.fixture
def settings(tmp_path) -> Settings:
    return Settings(data_dir=tmp_path / "data", auto_validate=False, background_ingest_bytes=4 * MiB,
                    max_upload_bytes=256 * MiB)


@pytest.fixture
def api(settings):
    svc = Services(settings)
    bearer, _ = create_token(svc.catalog, "rig", ["read", "upload"])
    with TestClient(create_app(settings, svc)) as c:
        c.headers["Authorization"] = f"Bearer {bearer}"
        yield c, svc
    svc.shutdown()


def post(client, data: bytes, filename="run.csv", ctype="text/csv", files=None, **fields):
    fields.setdefault("rig", "bench-a")
    return client.post("/api/v1/runs", files={"file": (filename, data, ctype), **(files or {})}, data=fields)


def problem(r, status: int) -> dict:
    assert r.status_code == status, r.text[:500]
    assert r.headers["content-type"].startswith(PROBLEM)
    body = r.json()
    assert body["status"] == status and body["detail"]
    return body


def nothing_left(svc: Services) -> None:
    d = svc.settings.data_dir
    assert list((d / "tmp").iterdir()) == []
    assert list((d / "uploads").iterdir()) == []
    assert [p for p in (d / "runs").iterdir() if p.is_file()] == []


def test_deeply_nested_jsonl_is_422_and_leaves_no_upload(api):
    c, svc = api
    deep = b'{"t_s": 0, "slave_q1_mm": ' + b"[" * 100_000 + b"]" * 100_000 + b"}\n"
    body = problem(post(c, deep, "deep.jsonl", "application/x-ndjson"), 422)
    assert body["row"] == 1 and "MRLAB_MAX_JSON_DEPTH" in body["reason"]
    nothing_left(svc)


def test_zip_bomb_upload_is_refused_fast(api):
    c, svc = api
    import io

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z, z.open("img.dcm", "w", force_zip64=True) as fh:
        for _ in range(100):
            fh.write(bytes(MiB))
    cpu0 = time.process_time()  # CPU, not wall: a loaded machine must not fail the bound
    body = problem(post(c, buf.getvalue(), "scan.zip", "application/zip", configuration="baseline"), 422)
    assert time.process_time() - cpu0 < 5
    assert "decompression bomb" in body["reason"] and body["file"] == "scan.zip"
    nothing_left(svc)


def test_an_unknown_60_kb_column_name_gives_a_short_error(api):
    c, _ = api
    r = post(c, b"t_s," + b"w" * 60_000 + b"\n0,1\n")
    body = problem(r, 422)
    assert len(r.content) < 5000 and "more characters" in body["column"]


def test_a_durable_job_over_a_bound_fails_for_good_with_short_text(api, settings):
    c, svc = api
    data = b"t_s," + b"h" * (5 * MiB) + b"\n0,1\n"  # above background_ingest_bytes: a 202 job
    r = post(c, data)
    assert r.status_code == 202, r.text[:300]
    job_url = r.headers["Location"]
    for _ in range(200):
        j = c.get(job_url)
        if j.json()["status"] in ("done", "failed"):
            break
        time.sleep(0.05)
    assert j.json()["status"] == "failed" and len(j.content) < 5000
    assert "MRLAB_MAX_HEADER_BYTES" in j.json()["problem"]["reason"]
    again = Services(settings)  # a restart resumes nothing: the job ended
    try:
        assert again.startup().resumed_jobs == []
    finally:
        again.shutdown()


def test_a_job_the_service_keeps_dying_in_is_refused_after_its_attempts(api, settings):
    c, svc = api
    data = bench_csv(60_000, seed=3)
    assert len(data) > settings.background_ingest_bytes
    r = post(c, data)
    assert r.status_code == 202
    job_id = r.json()["id"]
    for _ in range(200):
        if c.get(f"/api/v1/jobs/{job_id}").json()["status"] in ("done", "failed"):
            break
        time.sleep(0.05)
    with svc.catalog.session() as s:  # as if the service had died in it INGEST_ATTEMPTS times
        job = s.get(Job, job_id)
        params = json.loads(job.params_json)
        params["attempts"] = INGEST_ATTEMPTS
        job.params_json, job.status, job.run_id = json.dumps(params), "running", None
    again = Services(settings)
    try:
        assert again.startup().resumed_jobs == [job_id]
    finally:
        again.shutdown()  # waits for the resumed job
    with svc.catalog.session() as s:
        job = s.get(Job, job_id)
        assert job.status == "failed" and job.run_id is None
        assert "refused for good" in json.loads(job.problem_json)["fields"]["reason"]


@pytest.mark.parametrize("case, fields, status, field", [
    ("100 text fields", {f"f{i}": "x" for i in range(100)}, 413, None),
    ("a 100 KB field", {"notes": "n" * 100_000}, 413, "notes"),
    ("1.2 MB of fields", {f"notes{i}": "n" * 60_000 for i in range(20)}, 413, None),
])
def test_form_text_is_bounded(api, case, fields, status, field):
    c, svc = api
    body = problem(post(c, bench_csv(50), **fields), status)
    if field:
        assert body["field"] == field
    assert list((svc.settings.data_dir / "tmp").iterdir()) == []


@pytest.mark.parametrize("headers, reason", [
    ("X-Pad: " + "p" * 20_000 + "\r\n", "header size"),
    ("".join(f"X-Pad-{i}: {'p' * 100}\r\n" for i in range(40)), "header count"),
])
def test_part_headers_are_bounded_by_the_multipart_parser(api, headers, reason):
    c, svc = api
    boundary = "b0undary"
    body = (f"--{boundary}\r\nContent-Disposition: form-data; name=\"rig\"\r\n{headers}\r\nr\r\n"
            f"--{boundary}--\r\n").encode()
    r = c.post("/api/v1/runs", content=body, headers={"Content-Type": f"multipart/form-data; boundary={boundary}"})
    assert reason in problem(r, 422)["reason"]


def test_a_second_file_part_is_refused_and_both_temp_files_go(api):
    c, svc = api
    r = c.post("/api/v1/runs", files=[("file", ("a.csv", bench_csv(50), "text/csv")),
                                      ("file", ("b.csv", bench_csv(60), "text/csv"))], data={"rig": "r"})
    assert problem(r, 422)["field"] == "file"
    nothing_left(svc)


def test_a_profile_part_past_its_bound(api):
    c, _ = api
    r = post(c, bench_csv(50), files={"profile": ("p.toml", b"# " + b"x" * (2 * MiB), "text/plain")})
    assert problem(r, 413)["field"] == "profile"


@pytest.mark.parametrize("profile", [b"[1, 2]", b'"columns"', b"3", b'{"ignore": 5}', b'{"columns": {"a": [1]}}',
                                     b"[" * 50_000])
def test_a_profile_that_is_not_a_table_is_422(api, profile):
    c, _ = api
    body = problem(post(c, bench_csv(50), files={"profile": ("p.json", profile, "application/json")}), 422)
    assert body["file"] == "p.json"


def test_topic_windows_take_any_max_points_from_2(api):
    c, _ = api
    r = post(c, bench_csv(3000, seed=1))
    run = r.json()["run"]
    for ch in run["channels"]:
        for method in ("minmax", "lttb"):
            for n in (2, 3, 4, 5, 7, 11, 15):
                w = c.get(f"/api/v1/runs/{run['id']}/topics{ch['topic']}", params={"max_points": n, "decimation": method})
                assert w.status_code == 200, (ch["topic"], method, n, w.text[:200])
                body = w.json()
                assert 2 <= body["count"] <= n and len(body["t_s"]) == body["count"]
                assert np.all(np.diff(body["t_s"]) > 0)
