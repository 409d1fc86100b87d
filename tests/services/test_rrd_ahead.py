"""The `.rrd` exported ahead after an upload's validation (`Settings.rrd_ahead`): the first
GET finds the file the route would have exported (same bytes, no second export); an offer
while the worker exports or while other uploads are in flight is dropped; a run that
changes afterwards is exported afresh on its next GET; off by default outside `mrlab serve`."""

from __future__ import annotations

import os
import threading

import pytest
from fastapi.testclient import TestClient

from mrlab.api.app import create_app
from mrlab.replay import cache as replay_cache
from mrlab.services import Services
from mrlab.services.replays import rrd_cache_dir
from mrlab.settings import Settings
from mrlab.store.catalog.tokens import create_token
from tests.helpers import bench_frame


def _settings(tmp_path, **kw) -> Settings:
    return Settings(data_dir=tmp_path / "data", auto_validate=True, ingest_processes=False, **kw)


@pytest.fixture
def ahead(tmp_path):
    svc = Services(_settings(tmp_path, rrd_ahead=True))
    bearer, _ = create_token(svc.catalog, "rig", ["read", "upload"])
    with TestClient(create_app(svc.settings, svc)) as c:
        yield c, svc, {"Authorization": f"Bearer {bearer}"}
    svc.shutdown()


def _upload(client, headers, rows: int, seed: int) -> str:
    data = bench_frame(rows, seed=seed).to_csv(index=False).encode()
    r = client.post("/api/v1/runs", headers=headers, files={"file": ("run.csv", data, "text/csv")},
                    data={"rig": "bench-a", "kind": "staircase"})
    assert r.status_code == 201, r.text
    return r.json()["run"]["id"]


def _count_exports(monkeypatch) -> list[str]:
    calls: list[str] = []
    real = replay_cache.export_run_file

    def counted(mcap, out, **kw):
        calls.append(kw["recording_id"])
        return real(mcap, out, **kw)

    monkeypatch.setattr(replay_cache, "export_run_file", counted)
    return calls


def test_the_first_get_finds_the_rrd_exported_after_validation(ahead, monkeypatch):
    client, svc, headers = ahead
    calls = _count_exports(monkeypatch)
    run_id = _upload(client, headers, 3000, seed=1)
    assert svc.rrd_ahead is not None and svc.rrd_ahead.wait(60)
    got = svc.rrd_ahead.done[run_id]
    assert got.path is not None and os.path.isfile(got.path) and got.cpu_s > 0
    assert calls == [f"run-{run_id}"]
    r = client.get(f"/api/v1/runs/{run_id}/rrd", headers=headers)
    assert r.status_code == 200
    assert calls == [f"run-{run_id}"]  # the GET exported nothing
    with open(got.path, "rb") as fh:
        assert r.content == fh.read()
    assert svc.store.exists(f"runs/{run_id}.verdicts.mcap")  # exported with the verdicts of the validation


def test_a_run_changed_after_the_export_is_exported_afresh(ahead, monkeypatch):
    client, svc, headers = ahead
    run_id = _upload(client, headers, 2000, seed=2)
    assert svc.rrd_ahead.wait(60)
    first = svc.rrd_ahead.done[run_id].path
    calls = _count_exports(monkeypatch)
    sidecar = svc.store.runs_dir / f"{run_id}.verdicts.mcap"
    st = sidecar.stat()
    os.utime(sidecar, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # a new validation rewrites the sidecar
    assert client.get(f"/api/v1/runs/{run_id}/rrd", headers=headers).status_code == 200
    assert calls == [f"run-{run_id}"]
    left = sorted(p.name for p in rrd_cache_dir(svc).glob(f"{run_id}.*.rrd"))
    assert len(left) == 1 and left[0] != os.path.basename(first)


def test_offers_are_dropped_while_the_worker_exports_or_uploads_wait(ahead, monkeypatch):
    client, svc, headers = ahead
    gate, entered = threading.Event(), threading.Event()
    real = replay_cache.export_run_file

    def slow(mcap, out, **kw):
        entered.set()
        assert gate.wait(30)
        return real(mcap, out, **kw)

    monkeypatch.setattr(replay_cache, "export_run_file", slow)
    a = _upload(client, headers, 1500, seed=3)
    assert entered.wait(30)
    b = _upload(client, headers, 1500, seed=4)  # answered while a's export runs: b is not queued
    gate.set()
    assert svc.rrd_ahead.wait(60)
    assert a in svc.rrd_ahead.done and b not in svc.rrd_ahead.done
    assert not svc.rrd_ahead.offer(b, others_waiting=True)  # uploads in flight: dropped too
    assert svc.rrd_ahead.skipped == 2 and svc.rrd_ahead.started == 1
    assert client.get(f"/api/v1/runs/{b}/rrd", headers=headers).status_code == 200  # a miss exports on demand


def test_a_run_deleted_during_its_export_leaves_no_file(ahead, monkeypatch):
    client, svc, headers = ahead
    from mrlab.services import rrd_ahead as mod

    run_id = _upload(client, headers, 1500, seed=5)
    assert svc.rrd_ahead.wait(60)
    out = svc.rrd_ahead.done[run_id].path
    os.unlink(out)
    monkeypatch.setattr(mod, "find_run", lambda s, rid: None)  # deleted while it was exported
    got = mod.export_ahead(svc, run_id)
    assert got.path is None and not os.path.exists(out)


def test_a_warmed_worker_still_takes_the_first_offer(ahead, monkeypatch):
    client, svc, headers = ahead
    svc.rrd_ahead.warm()
    run_id = _upload(client, headers, 1500, seed=6)
    assert svc.rrd_ahead.wait(60) and run_id in svc.rrd_ahead.done


def test_off_outside_the_service(tmp_path):
    svc = Services(_settings(tmp_path))
    try:
        assert svc.rrd_ahead is None
    finally:
        svc.shutdown()


def test_wait_returns_once_the_export_is_recorded(ahead, monkeypatch):
    """A future's waiters wake before its done-callbacks run: `wait` must not return until
    the callback has put the run in `done` (a fresh clone once found it missing)."""
    client, svc, headers = ahead
    from mrlab.services.rrd_ahead import RrdAhead

    real = RrdAhead._record

    def slow_record(self, run_id, fut):
        threading.Event().wait(0.3)  # the callback thread descheduled after the future completed
        real(self, run_id, fut)

    monkeypatch.setattr(RrdAhead, "_record", slow_record)
    run_id = _upload(client, headers, 1500, seed=7)
    assert svc.rrd_ahead.wait(60)
    assert run_id in svc.rrd_ahead.done
