"""DELETE /api/v1/runs/{id}: admin only, removes the row and every file of the run (MCAP,
verdicts, upload, cached exports), audited in a trail that outlives the run; 404 for an
unknown or already deleted run, 409 while a job on it runs; `mrlab runs rm`."""

from __future__ import annotations

import io
import json

from sqlalchemy import select

from mrlab.cli import exits
from mrlab.cli.main import main
from mrlab.services import jobs
from mrlab.store.catalog.tables import Channel, Job, Run, RunTag, Upload, Validation, VerdictRow
from tests.helpers import bench_csv


def _upload(client, headers, rows=600, tags="a,b"):
    files = {"file": ("run.csv", io.BytesIO(bench_csv(rows)), "text/csv")}
    r = client.post("/api/v1/runs", headers=headers, files=files, data={"rig": "rig-a", "tags": tags})
    assert r.status_code == 201, r.text
    return r.json()["run"]["id"]


def _count(services, model, **where) -> int:
    with services.catalog.session() as s:
        q = select(model)
        for k, v in where.items():
            q = q.where(getattr(model, k) == v)
        return len(s.scalars(q).all())


def test_delete_removes_row_files_and_caches_and_keeps_the_audit(client, tokens, services):
    run_id = _upload(client, tokens["rig"])
    other = _upload(client, tokens["rig"], rows=700)
    assert client.post(f"/api/v1/runs/{run_id}/validate", headers=tokens["rig"]).status_code == 200
    assert client.patch(f"/api/v1/runs/{run_id}", headers=tokens["rig"], json={"operator": "ana"}).status_code == 200
    # derived files: a Foxglove view of the run, and a cached export of it and of a comparison
    assert client.get(f"/api/v1/runs/{run_id}/mcap?robot=true", headers=tokens["reader"]).status_code == 200
    cache = services.settings.data_dir / "cache" / "rrd"
    cache.mkdir(parents=True, exist_ok=True)
    for name in (f"{run_id}.free.bp4.k.rrd", f".{run_id}.lock", f"cmp.{other}-vs-{run_id}.free.bp4.k.rrd",
                 f"{other}.free.bp4.k.rrd"):
        (cache / name).write_bytes(b"x")
    with services.catalog.session() as s:
        run = s.get(Run, run_id)
        mcap, upload = services.store.local(run.mcap_path), s.get(Upload, run.upload_id)
        upload_file = services.store.local(upload.path)
    sidecar = mcap.with_name(mcap.name.removesuffix(".mcap") + ".verdicts.mcap")
    assert mcap.is_file() and upload_file.is_file() and sidecar.is_file()

    for who in ("rig", "reader"):
        r = client.delete(f"/api/v1/runs/{run_id}", headers=tokens[who])
        assert r.status_code == 403 and r.headers["content-type"] == "application/problem+json"
    r = client.delete(f"/api/v1/runs/{run_id}", headers=tokens["admin"])
    assert r.status_code == 204 and r.content == b""

    assert not mcap.exists() and not upload_file.exists() and not sidecar.exists()
    assert sorted(p.name for p in cache.iterdir()) == [f"{other}.free.bp4.k.rrd"]
    assert not list((services.settings.data_dir / "cache" / "mcap").glob(f"{run_id}.*"))
    assert _count(services, Run, id=run_id) == 0 and _count(services, Upload, id=upload.id) == 0
    for model in (Channel, RunTag, Validation, VerdictRow):
        assert _count(services, model, run_id=run_id) == 0, model
    assert client.get(f"/api/v1/runs/{run_id}", headers=tokens["reader"]).status_code == 404
    assert client.get(f"/api/v1/runs/{other}/mcap", headers=tokens["reader"]).status_code == 200  # others untouched

    trail = client.get(f"/api/v1/runs/{run_id}/audit", headers=tokens["reader"]).json()["items"]
    assert [a["field"] for a in trail] == ["operator", "deleted"]
    gone = json.loads(trail[-1]["old"])
    assert trail[-1]["who"] == "admin" and gone["rig"] == "rig-a" and gone["mcap_path"].endswith(f"{run_id}.mcap")

    again = client.delete(f"/api/v1/runs/{run_id}", headers=tokens["admin"])
    assert again.status_code == 404 and run_id in again.json()["detail"]
    assert client.delete("/api/v1/runs/run_never", headers=tokens["admin"]).status_code == 404
    assert client.get("/api/v1/runs/run_never/audit", headers=tokens["reader"]).status_code == 404
    # the same bytes uploaded again become the run again, with the trail of its first life
    assert _upload(client, tokens["rig"]) == run_id
    assert [a["field"] for a in client.get(f"/api/v1/runs/{run_id}/audit",
                                           headers=tokens["reader"]).json()["items"]] == ["operator", "deleted"]


def test_delete_refused_while_a_job_runs_and_fails_queued_ones(client, tokens, services):
    run_id = _upload(client, tokens["rig"])
    with services.catalog.session() as s:
        running = jobs.queue_job(s, "validate", run_id=run_id)
        running.status = "running"
        queued = jobs.queue_job(s, "validate", run_id=run_id)
        running_id, queued_id = running.id, queued.id
    r = client.delete(f"/api/v1/runs/{run_id}", headers=tokens["admin"])
    assert r.status_code == 409 and r.json()["job_id"] == running_id and "running validate job" in r.json()["detail"]
    assert client.get(f"/api/v1/runs/{run_id}", headers=tokens["reader"]).status_code == 200
    assert services.job(queued_id).status == "queued"  # the refusal changed nothing
    with services.catalog.session() as s:
        s.get(Job, running_id).status = "done"
    assert client.delete(f"/api/v1/runs/{run_id}", headers=tokens["admin"]).status_code == 204
    failed = services.job(queued_id)
    assert failed.status == "failed" and "was deleted" in json.loads(failed.problem_json)["message"]


def test_an_upload_shared_with_a_pending_job_is_kept(client, tokens, services):
    run_id = _upload(client, tokens["rig"])
    with services.catalog.session() as s:
        upload_id = s.get(Run, run_id).upload_id
        jobs.queue_job(s, "ingest", upload_id=upload_id)
    assert client.delete(f"/api/v1/runs/{run_id}", headers=tokens["admin"]).status_code == 204
    assert _count(services, Upload, id=upload_id) == 1


def test_cli_runs_rm(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("MRLAB_DATA_DIR", str(tmp_path / "data"))
    csv = tmp_path / "run.csv"
    csv.write_bytes(bench_csv(500))
    assert main(["ingest", "--json", str(csv), "--rig", "rig-a"]) == 0
    run_id = json.loads(capsys.readouterr().out)["run_id"]
    assert main(["runs", "rm", run_id]) == exits.USAGE  # stdin is no terminal: --yes is needed
    assert "--yes" in capsys.readouterr().err
    assert main(["runs", "rm", run_id, "--yes", "--who", "ana", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["run_id"] == run_id and f"runs/{run_id}.mcap" in out["files"] and out["upload_removed"]
    assert main(["runs", "rm", run_id, "--yes"]) == exits.NOT_FOUND
    capsys.readouterr()
    assert main(["runs", "audit", "--json", run_id]) == 0
    trail = json.loads(capsys.readouterr().out)
    assert [(r["who"], r["field"]) for r in trail] == [("ana", "deleted")]
