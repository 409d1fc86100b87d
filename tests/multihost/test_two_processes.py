"""The operator's trial of issue 20: PostgreSQL + SeaweedFS + two `mrlab serve` processes
(one secret key) + a Dask LocalCluster for the nightly. Identical uploads to both hosts at
once, kill -9 of a host mid-upload and its restart, S3 and PostgreSQL cut mid-request;
then 0 acknowledged uploads lost, 0 mismatches between catalog and bucket, every answer
2xx, 4xx or 503 (never 500), the same window on both hosts, and the nightly on Dask
validates every run. Every phase sends files no host has seen, so each fault hits ingests
in flight. The default run is one cycle of each fault, 2 new files a phase, and validates
the nightly in the server process (test_dask_workers.py runs it on a LocalCluster); the
soak (`-m slow`) is 3 cycles of 3 new files a phase with the nightly on dask-local. The
figures are printed (docs/scaling.md records them)."""

from __future__ import annotations

import threading
import time
import uuid
from urllib.parse import urlparse

import httpx
import pytest

from tests.helpers import bench_csv
from tests.multihost.cluster import SECRET, ServiceHost, mismatches
from tests.multihost.proxy import Cuttable


@pytest.fixture
def cluster(request, tmp_path, s3_endpoint, empty_pg):
    from mrlab.store.catalog import Catalog
    from mrlab.store.catalog.tokens import create_token
    from mrlab.store.s3 import S3Store

    s3p = Cuttable(("127.0.0.1", urlparse(s3_endpoint).port))
    pg = urlparse(empty_pg)
    pgp = Cuttable((pg.hostname, pg.port))
    db_url = empty_pg.replace(f"{pg.hostname}:{pg.port}", f"127.0.0.1:{pgp.port}", 1)
    store_url = f"s3://mrlab-test/p-{uuid.uuid4().hex[:8]}?endpoint=http://127.0.0.1:{s3p.port}"
    S3Store(tmp_path / "setup", store_url).ensure_bucket()
    cat = Catalog(db_url)
    bearer, _ = create_token(cat, "trial", ["read", "upload", "admin"])
    cat.dispose()
    import os

    env = {**os.environ, "MRLAB_DATABASE_URL": db_url, "MRLAB_STORE_URL": store_url, "MRLAB_SECRET_KEY": SECRET,
           "MRLAB_AUTO_VALIDATE": "false", "MRLAB_BACKGROUND_INGEST_BYTES": str(600_000),
           "MRLAB_UPLOAD_CONCURRENCY_PER_TOKEN": "32", "MRLAB_NIGHTLY_EXECUTOR": "dask-local" if request.node.get_closest_marker("slow") else "inprocess",
           "MRLAB_CACHE_MAX_BYTES": str(64 * 1024**2), "MRLAB_JOB_POLL_S": "1",
           "MRLAB_JOB_LEASE_S": "10", "MRLAB_JOB_HEARTBEAT_S": "2"}
    hosts = [ServiceHost(n, tmp_path / n, env) for n in ("a", "b")]
    _each(hosts, ServiceHost.start)  # at once, as an operator's hosts would (migrations under the lock)
    yield hosts, {"Authorization": f"Bearer {bearer}"}, db_url, store_url, s3p, pgp
    _each(hosts, ServiceHost.stop)
    s3p.close()
    pgp.close()


def _each(hosts, fn) -> None:
    errors: list[BaseException] = []

    def run(x):
        try:
            fn(x)
        except BaseException as exc:  # re-raised below, in this thread
            errors.append(exc)

    threads = [threading.Thread(target=run, args=(x,)) for x in hosts]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        raise errors[0]


def test_two_service_processes_under_faults(cluster, tmp_path):
    _trial(cluster, tmp_path, per_phase=2, cycles=1, nightly_workers=1)


@pytest.mark.slow
def test_two_service_processes_soak(cluster, tmp_path):
    _trial(cluster, tmp_path, per_phase=3, cycles=3, nightly_workers=2)


def _trial(cluster, tmp_path, *, per_phase: int, cycles: int, nightly_workers: int) -> None:
    hosts, h, db_url, store_url, s3p, pgp = cluster
    a, b = hosts
    n_files = per_phase * (1 + 3 * cycles)
    # odd files are small (ingested in the request: 201/200), even ones large (background: 202)
    files = {f"f{i}.csv": bench_csv(4000 if i % 2 else 30_000, seed=200 + i) for i in range(n_files)}
    fresh = iter(list(files))

    def new_files() -> list[str]:
        return [next(fresh) for _ in range(per_phase)]

    answers: list[tuple[str, str, int, dict]] = []  # (phase, file, status, body)
    lock = threading.Lock()
    phases: dict[str, float] = {}
    t0 = time.monotonic()

    def send(phase: str, host: ServiceHost, name: str) -> None:
        try:
            r = httpx.post(f"{host.url}/api/v1/runs", headers=h, data={"rig": "rig-a"},
                           files={"file": (name, files[name], "text/csv")}, timeout=120)
            code, body = r.status_code, r.json()
        except httpx.HTTPError as exc:  # a host killed mid-request: no answer at all
            code, body = 0, {"error": type(exc).__name__}
        with lock:
            answers.append((phase, name, code, body))

    def burst(phase: str, pairs, fault=None) -> None:
        t = time.monotonic()
        threads = [threading.Thread(target=send, args=(phase, host, n)) for host, n in pairs]
        for th in threads:
            th.start()
        if fault is not None:
            fault()
        for th in threads:
            th.join()
        phases[phase] = phases.get(phase, 0.0) + time.monotonic() - t

    names = list(files)
    # 1. the same files to both hosts at once
    burst("identical", [(x, n) for n in new_files() for x in (a, b)])
    for _ in range(cycles):
        # 2. kill -9 host a mid-upload (and mid-ingest), restart it; b gets one of them too
        def kill_a():
            time.sleep(0.3)
            a.kill9()
        batch = new_files()
        burst("kill9", [(a, n) for n in batch] + [(b, batch[0])], kill_a)
        t = time.monotonic()
        a.start()
        phases["restart"] = phases.get("restart", 0.0) + time.monotonic() - t
        # 3. S3 and 4. PostgreSQL stopped mid-request (for both hosts), then back
        for phase, proxy in (("s3-cut", s3p), ("pg-cut", pgp)):
            def cut(proxy=proxy):
                time.sleep(0.1)
                proxy.down()
                time.sleep(1.0)
                proxy.up()
            burst(phase, [(x, n) for n in new_files() for x in (a, b)], cut)
    # every file, sent once more, is a run (a retry of any refused one)
    burst("resend", [(a, n) for n in names])
    # background ingests (202) of any phase finish: on their host, or after its restart
    job_ids = {body["id"] for _, _, c, body in answers if c == 202}
    t = time.monotonic()
    deadline = t + 150
    jobs: dict[str, dict] = {}
    while time.monotonic() < deadline:
        jobs = {j: httpx.get(f"{b.url}/api/v1/jobs/{j}", headers=h, timeout=30).json() for j in job_ids}
        if all(j["status"] in ("done", "failed") for j in jobs.values()):
            break
        time.sleep(0.5)
    phases["jobs"] = time.monotonic() - t
    failed = {j: (v["status"], v["problem"]) for j, v in jobs.items() if v["status"] != "done"}
    assert not failed, failed
    fault_s = time.monotonic() - t0

    codes = [c for _, _, c, _ in answers]
    assert 500 not in codes and all(c in (0, 200, 201, 202, 409, 422, 503) for c in codes), \
        [(p, n, c, b.get("detail")) for p, n, c, b in answers if c >= 500 and c != 503]
    listed = {r["id"] for r in httpx.get(f"{a.url}/api/v1/runs", headers=h, params={"limit": 500},
                                         timeout=30).json()["items"]}
    acked = {body["run"]["id"] for _, _, c, body in answers if c in (200, 201)}
    acked |= {j["run_id"] for j in jobs.values()}
    lost = acked - listed
    assert not lost, lost
    assert len(listed) == n_files, sorted(listed)  # one run per distinct file, whoever wrote it
    bad = mismatches(db_url, store_url, tmp_path / "check")
    assert bad == [], bad
    # the same window from both hosts (b reads with ranged GETs unless cached)
    rid = sorted(listed)[0]
    wa = httpx.get(f"{a.url}/api/v1/runs/{rid}/topics/slave/actuators", headers=h, params={"start": 1, "end": 2}).json()
    wb = httpx.get(f"{b.url}/api/v1/runs/{rid}/topics/slave/actuators", headers=h, params={"start": 1, "end": 2}).json()
    assert "count" in wa and "count" in wb, (wa, wb)
    assert wa["count"] == wb["count"] > 0 and wa["columns"] == wb["columns"]
    # the nightly on a Dask LocalCluster validates every run
    t1 = time.monotonic()
    rep = httpx.post(f"{b.url}/api/v1/reports", headers=h, params={"workers": nightly_workers, "format": "json"},
                     timeout=600)
    assert rep.status_code == 201, rep.text
    body = rep.json()
    assert body["n_runs"] == n_files and body["errors"] == [], body["errors"]
    nightly_s = time.monotonic() - t1
    by_code: dict[int, int] = {}
    for c in codes:
        by_code[c] = by_code.get(c, 0) + 1
    print(f"\nmultihost: {n_files} files, {cycles} fault cycle(s), {len(answers)} uploads in {fault_s:.1f} s "
          f"({', '.join(f'{k} {v:.1f} s' for k, v in phases.items())}), answers {dict(sorted(by_code.items()))}, "
          f"{len(job_ids)} background jobs done, {len(listed)} runs, 0 lost, 0 mismatches; nightly on "
          f"{b.env['MRLAB_NIGHTLY_EXECUTOR']} ({nightly_workers} workers) {nightly_s:.1f} s, {body['n_validated']} validated, 0 errors")
