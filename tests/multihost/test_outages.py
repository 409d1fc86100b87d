"""S3 or PostgreSQL stopped (for one host, mid-request included): every answer is a 503
with Retry-After and a problem naming the component, never a 500; /health reports each
component; nothing is acknowledged that is not in both; the catalog and the bucket agree
afterwards, and the same request succeeds once the component is back."""

from __future__ import annotations

import threading
import time

from tests.helpers import bench_csv
from tests.multihost.test_shared_store import _bucket_matches_catalog, _upload


def _is_outage(r, component: str) -> None:
    assert r.status_code == 503, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    assert int(r.headers["Retry-After"]) >= 1
    body = r.json()
    assert body["component"] == component and component in body["detail"], body


def test_store_down(hosts):
    (a, b), h = hosts
    ok = _upload(a, h, bench_csv(2000, seed=1))
    assert ok.status_code == 201
    run_id = ok.json()["run"]["id"]
    a.s3_proxy.down()
    health = a.client.get("/health")
    assert health.status_code == 503 and health.json()["components"]["store"]["status"] == "unavailable"
    assert health.json()["components"]["catalog"]["status"] == "ok"
    assert int(health.headers["Retry-After"]) >= 1
    body = bench_csv(2000, seed=2)
    _is_outage(_upload(a, h, body), "store")
    (a.services.store.runs_dir / f"{run_id}.mcap").unlink(missing_ok=True)  # uncached: must come from S3
    _is_outage(a.client.get(f"/api/v1/runs/{run_id}/topics/slave/actuators", headers=h,
                            params={"start": 0.1, "end": 0.2}), "store")
    _is_outage(a.client.get(f"/api/v1/runs/{run_id}/mcap", headers=h), "store")
    assert b.client.get("/health").status_code == 200  # the other host still reaches the bucket
    a.s3_proxy.up()
    assert a.client.get("/health").status_code == 200
    again = _upload(a, h, body)
    assert again.status_code == 201, again.text
    assert _bucket_matches_catalog(a.services.store, a.services.catalog) == []


def test_catalog_down(hosts):
    (a, b), h = hosts
    a.pg_proxy.down()
    health = a.client.get("/health")
    assert health.status_code == 503
    comps = health.json()["components"]
    assert comps["catalog"]["status"] == "unavailable" and comps["store"]["status"] == "ok"
    _is_outage(a.client.get("/api/v1/runs", headers=h), "catalog")
    body = bench_csv(2000, seed=4)
    _is_outage(_upload(a, h, body), "catalog")
    a.pg_proxy.up()
    deadline = time.monotonic() + 20
    while a.client.get("/health").status_code != 200 and time.monotonic() < deadline:
        time.sleep(0.2)
    r = _upload(a, h, body)
    assert r.status_code == 201, r.text
    assert _bucket_matches_catalog(a.services.store, a.services.catalog) == []


def test_components_cut_mid_upload(hosts):
    """A cut while uploads are in flight: each answer is 201/200 (then durable in both) or
    503; after recovery every acknowledged run is in the catalog and the bucket."""
    (a, b), h = hosts
    answers: list[tuple[int, str | None, str | None]] = []
    bodies = [bench_csv(20_000, seed=100 + i) for i in range(6)]

    def send(i: int) -> None:
        r = _upload(a, h, bodies[i], name=f"cut{i}.csv")
        j = r.json()
        answers.append((r.status_code, (j.get("run") or {}).get("id"), j.get("component")))

    for proxy in (a.s3_proxy, a.pg_proxy):
        answers.clear()
        threads = [threading.Thread(target=send, args=(i,)) for i in range(len(bodies))]
        for t in threads:
            t.start()
        time.sleep(0.3)
        proxy.down()
        for t in threads:
            t.join()
        proxy.up()
        codes = sorted(c for c, _, _ in answers)
        assert set(codes) <= {200, 201, 503}, answers
        deadline = time.monotonic() + 20
        while a.client.get("/health").status_code != 200 and time.monotonic() < deadline:
            time.sleep(0.2)
        acked = {rid for c, rid, _ in answers if c in (200, 201)}
        listed = {r["id"] for r in b.client.get("/api/v1/runs", headers=h, params={"limit": 100}).json()["items"]}
        assert acked <= listed
        for i in range(len(bodies)):  # every refused upload goes through when resent
            r = _upload(a, h, bodies[i], name=f"cut{i}.csv")
            assert r.status_code in (200, 201), r.text
    assert _bucket_matches_catalog(a.services.store, a.services.catalog) == []
