"""Per-token limits on the heavy writes (429 with Retry-After, problem details) and the
bounded ingest pool (never more than `workers` ingests at once, memory trimmed after)."""

from __future__ import annotations

import asyncio
import threading
import time

import pytest
from fastapi.testclient import TestClient

from mrlab.api.app import create_app
from mrlab.api.problem_types import status_of
from mrlab.api.ratelimit import TokenLimiter, retry_after_header
from mrlab.errors import TooManyRequests
from mrlab.ingest.pool import INGEST_NICE, IngestPool, release_memory
from mrlab.services import Services
from mrlab.settings import Settings
from mrlab.store.catalog.tokens import create_token
from tests.helpers import bench_csv


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def test_concurrency_bound_per_token():
    clock = Clock()
    lim = TokenLimiter(2, 600, clock=clock)
    lim.acquire("a")
    lim.acquire("a")
    clock.t += 60  # the bucket is full again: only the concurrency holds "a" back
    with pytest.raises(TooManyRequests) as err:
        lim.acquire("a")
    assert err.value.context["limit"] == "concurrency" and status_of(err.value) == 429
    lim.acquire("b")  # another token is not held back
    lim.release("a")
    lim.acquire("a")


@pytest.mark.parametrize("rate_per_minute", [6.0, 60.0, 600.0])
def test_rate_bound_refills_at_its_rate(rate_per_minute):
    clock = Clock()
    lim = TokenLimiter(3, rate_per_minute, clock=clock)
    for _ in range(int(lim.burst)):  # the burst: 10 s of the rate, at least the concurrency
        lim.acquire("a")
        lim.release("a")
    with pytest.raises(TooManyRequests) as err:
        lim.acquire("a")
    wait = err.value.retry_after_s
    assert wait == pytest.approx(60.0 / rate_per_minute, rel=1e-9)
    clock.t += wait * 0.99
    with pytest.raises(TooManyRequests):
        lim.acquire("a")
    clock.t += wait * 0.02
    lim.acquire("a")  # refilled once Retry-After has passed
    # admitted over a long stretch: the rate, not more
    lim.release("a")
    admitted, start = 0, clock.t
    while clock.t < start + 600:
        clock.t += 0.05
        try:
            lim.acquire("a")
        except TooManyRequests:
            continue
        lim.release("a")
        admitted += 1
    assert abs(admitted - rate_per_minute * 10) <= 1


def test_retry_after_is_whole_seconds_at_least_one():
    assert [retry_after_header(x) for x in (0.0, 0.2, 1.0, 1.01, 29.5)] == ["1", "1", "1", "2", "30"]


def test_limiter_forgets_idle_tokens():
    lim = TokenLimiter(1, 60, clock=Clock())
    for i in range(1000):
        lim.acquire(f"t{i}")
        lim.release(f"t{i}")
    assert len(lim._buckets) == 1000  # each spent its burst: remembered until refilled
    lim2 = TokenLimiter(1, 60, clock=(c := Clock()))
    for _ in range(100):
        c.t += 60
        lim2.acquire("x")
        lim2.release("x")
    assert len(lim2._buckets) <= 1


@pytest.fixture
def api(tmp_path):
    s = Settings(data_dir=tmp_path / "data", auto_validate=False, upload_concurrency_per_token=1,
                 upload_rate_per_minute=2)
    svc = Services(s)
    tokens = [create_token(svc.catalog, f"rig{i}", ["read", "upload"])[0] for i in range(2)]
    with TestClient(create_app(s, svc)) as c:
        yield c, [{"Authorization": f"Bearer {t}"} for t in tokens]
    svc.shutdown()


def test_upload_past_the_rate_is_429_with_retry_after(api):
    c, (a, b) = api
    files = lambda seed: {"file": ("r.csv", bench_csv(50, seed=seed), "text/csv")}  # noqa: E731
    assert c.post("/api/v1/runs", headers=a, files=files(1), data={"rig": "r"}).status_code == 201
    r = c.post("/api/v1/runs", headers=a, files=files(2), data={"rig": "r"})
    assert r.status_code == 429 and r.headers["content-type"].startswith("application/problem+json")
    assert 25 <= int(r.headers["Retry-After"]) <= 30
    assert r.json()["limit"] == "rate" and "MRLAB_UPLOAD_RATE_PER_MINUTE" in r.json()["detail"]
    assert c.post("/api/v1/runs", headers=b, files=files(2), data={"rig": "r"}).status_code == 201
    sim = c.post("/api/v1/simulations", headers=a, json={"protocol": "staircase"})
    assert sim.status_code == 429


def test_pool_runs_at_most_its_workers_at_once():
    pool = IngestPool(2)
    running, peak, lock = [0], [0], threading.Lock()

    def work():
        with lock:
            running[0] += 1
            peak[0] = max(peak[0], running[0])
        time.sleep(0.02)
        with lock:
            running[0] -= 1
        return 7

    async def many():
        return await asyncio.gather(*(pool.call(pool.run, work, size_bytes=32 << 20) for _ in range(12)))

    threads = [threading.Thread(target=pool.run, args=(work,)) for _ in range(4)]  # jobs share the slots
    for t in threads:
        t.start()
    assert asyncio.run(many()) == [7] * 12
    for t in threads:
        t.join()
    pool.shutdown()
    assert peak[0] == 2


def test_release_memory_runs_here():
    release_memory()  # glibc: malloc_trim; elsewhere a no-op, never an error


def test_pool_threads_run_niced_callers_do_not():
    import os

    pool = IngestPool(1)

    def nice_here():
        return os.getpriority(os.PRIO_PROCESS, threading.get_native_id())

    before = nice_here()
    assert pool.run(nice_here) == before  # the caller's own thread keeps its priority
    assert asyncio.run(pool.call(pool.run, nice_here)) == max(before, INGEST_NICE)
    pool.shutdown()
