"""Bad uploads get a 4xx problem-details body naming file, row, column and reason,
and leave nothing behind; runs already stored are untouched."""

from __future__ import annotations

import io

import pytest
from mcap.reader import make_reader

from tests.helpers import bench_csv

PROBLEM = "application/problem+json"


def post(client, headers, data: bytes, filename="run.csv", ctype="text/csv", **fields):
    fields.setdefault("rig", "bench-a")
    return client.post("/api/v1/runs", headers=headers, files={"file": (filename, data, ctype)}, data=fields)


def assert_problem(r, status: int, **expect):
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith(PROBLEM)
    body = r.json()
    assert body["status"] == status and body["detail"] and body["title"]
    for k, v in expect.items():
        assert body.get(k) == v, (k, body)
    return body


@pytest.fixture
def stored(client, tokens, services):
    """A run stored before the bad upload, to prove it is untouched."""
    r = post(client, tokens["rig"], bench_csv(300, seed=7))
    assert r.status_code == 201
    path = services.settings.data_dir / "runs" / f"{r.json()['run']['id']}.mcap"
    return r.json()["run"]["id"], path.read_bytes()


def _unchanged(client, tokens, services, stored):
    run_id, blob = stored
    runs = client.get("/api/v1/runs", headers=tokens["reader"]).json()
    assert [i["id"] for i in runs["items"]] == [run_id]
    assert (services.settings.data_dir / "runs" / f"{run_id}.mcap").read_bytes() == blob
    assert sorted(p.name for p in (services.settings.data_dir / "runs").iterdir() if p.is_file()) == [f"{run_id}.mcap"]
    assert list((services.settings.data_dir / "tmp").iterdir()) == []
    assert len(list((services.settings.data_dir / "uploads").iterdir())) == 1


CASES = [
    ("no time column", b"slave_q1_mm,line1_psi\n1,2\n", dict(column="t_s")),
    ("unknown column", b"t_s,slave_q1_mm,wobble\n0,1,2\n", dict(column="wobble")),
    ("unknown unit", b"t_s,slave_q1_furlong\n0,1\n0.001,2\n", dict(column="slave_q1_furlong")),
    ("wrong dimension", b"t_s,slave_q1_psi\n0,1\n", dict(column="slave_q1_psi")),
    ("non-monotonic", b"t_s,slave_q1_mm\n0,1\n0.002,2\n0.001,3\n", dict(row=3, column="t_s")),
    ("duplicate time", b"t_s,slave_q1_mm\n0,1\n0.001,2\n0.001,3\n", dict(row=3, column="t_s")),
    ("NaN", b"t_s,slave_q1_mm\n0,1\n0.001,nan\n", dict(row=2, column="slave_q1_mm")),
    ("empty cell", b"t_s,slave_q1_mm,line1_psi\n0,1,2\n0.001,,3\n", dict(row=2, column="slave_q1_mm")),
    ("not a number", b"t_s,slave_q1_mm\n0,1\n0.001,abc\n", dict(row=2, column="slave_q1_mm")),
    ("header only", b"t_s,slave_q1_mm\n", dict()),
    ("time beyond 2262", b"t_s,slave_q1_mm\n0,1\n1e10,2\n", dict(row=2, column="t_s")),
    ("time in wrong unit", b"t_ms,slave_q1_mm\n0,1\n1e20,2\n", dict(row=2, column="t_ms")),
]


@pytest.mark.parametrize("name,data,expect", CASES, ids=[c[0] for c in CASES])
def test_bad_csv_is_rejected_with_where_and_why(client, tokens, services, stored, name, data, expect):
    body = assert_problem(post(client, tokens["rig"], data, filename="bad.csv"), 422, file="bad.csv", **expect)
    assert body["reason"]
    _unchanged(client, tokens, services, stored)


def test_empty_file(client, tokens, services, stored):
    assert_problem(post(client, tokens["rig"], b"", filename="empty.csv"), 422, file="empty.csv")
    _unchanged(client, tokens, services, stored)


def test_wrong_content_type(client, tokens, services, stored):
    r = client.post("/api/v1/runs", headers={**tokens["rig"], "Content-Type": "application/json"}, content=b"{}")
    assert_problem(r, 415)
    _unchanged(client, tokens, services, stored)


def test_binary_garbage_is_unsupported(client, tokens, services, stored):
    assert_problem(post(client, tokens["rig"], bytes(range(256)) * 4, filename="x.bin", ctype="application/octet-stream"), 415)
    _unchanged(client, tokens, services, stored)


def test_oversize_upload(client, tokens, services, stored):
    services.settings.max_upload_bytes = 10_000
    assert_problem(post(client, tokens["rig"], bench_csv(2000)), 413)
    _unchanged(client, tokens, services, stored)


def test_missing_rig_and_bad_metadata(client, tokens, services, stored):
    r = client.post("/api/v1/runs", headers=tokens["rig"], files={"file": ("a.csv", bench_csv(10), "text/csv")})
    assert_problem(r, 422, field="rig")
    assert_problem(post(client, tokens["rig"], bench_csv(10), kind="juggling"), 422, field="kind")
    assert_problem(post(client, tokens["rig"], bench_csv(10), tubing_length_m="-3"), 422, field="tubing_length_m")
    assert_problem(post(client, tokens["rig"], bench_csv(10), colour="red"), 422, field="colour")
    _unchanged(client, tokens, services, stored)


def _mcap_bytes(client, tokens, run_id) -> bytes:
    return client.get(f"/api/v1/runs/{run_id}/mcap", headers=tokens["reader"]).content


def test_truncated_mcap_is_rejected_or_recovered_on_request(client, tokens, services, stored):
    run_id, _ = stored
    rows = 20_000
    other = post(client, tokens["rig"], bench_csv(rows, seed=3)).json()["run"]["id"]
    blob = _mcap_bytes(client, tokens, other)
    # cut inside the last data chunk (a fixed fraction of the file may fall in the message
    # indexes after the data, where a recovery rightly keeps every message)
    chunks = make_reader(io.BytesIO(blob)).get_summary().chunk_indexes
    assert len(chunks) >= 2, "the run should span several chunks"
    last = max(chunks, key=lambda c: c.chunk_start_offset)
    cut = blob[: last.chunk_start_offset + last.chunk_length // 2]
    body = assert_problem(post(client, tokens["rig"], cut, filename="cut.mcap", ctype="application/octet-stream"),
                          422, file="cut.mcap")
    assert "recover" in body["detail"]
    ok = post(client, tokens["rig"], cut, filename="cut.mcap", ctype="application/octet-stream", recover="true")
    assert ok.status_code == 201, ok.text
    run = ok.json()["run"]
    assert run["recovered"] is True and ok.json()["warnings"]
    assert 0 < run["message_count"] < 4 * rows


def test_corrupt_mcap_is_rejected(client, tokens, services, stored):
    run_id, blob = stored
    bad = bytearray(blob)
    bad[8:40] = b"\xff" * 32
    assert_problem(post(client, tokens["rig"], bytes(bad), filename="bad.mcap", ctype="application/octet-stream"),
                   422, file="bad.mcap")
    _unchanged(client, tokens, services, stored)


def test_unknown_run_and_topic_are_404(client, tokens, stored):
    run_id, _ = stored
    assert_problem(client.get("/api/v1/runs/run_nope", headers=tokens["reader"]), 404)
    assert_problem(client.get(f"/api/v1/runs/{run_id}/topics/no/such", headers=tokens["reader"]), 404)
    assert_problem(client.get(f"/api/v1/runs/{run_id}/topics/slave/actuators", headers=tokens["reader"],
                              params={"start": 2, "end": 1}), 422, field="end")
