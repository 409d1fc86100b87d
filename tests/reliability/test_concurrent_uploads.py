"""Ten identical uploads of new bytes at once (a rig retrying after a timeout), over the
ASGI app: one run, one 201 and nine 200s, and the catalog's start time and size are the
file's (the clock epoch of a relative-time log is fixed by the first writer)."""

from __future__ import annotations

import asyncio

import httpx
import pytest

from mrlab.api.app import create_app
from mrlab.services import Services
from mrlab.settings import Settings
from mrlab.store.catalog.tokens import create_token
from tests.helpers import bench_csv
from tests.reliability.durability import catalog_matches_files

N = 10


async def _storm(app, token: str, body: bytes, n: int) -> list[httpx.Response]:
    transport = httpx.ASGITransport(app=app)
    async with httpx.AsyncClient(transport=transport, base_url="http://test") as c:
        async def one(i: int) -> httpx.Response:
            return await c.post("/api/v1/runs", headers={"Authorization": f"Bearer {token}"},
                                files={"file": ("bench.csv", body, "text/csv")}, data={"rig": "bench-a"})
        return await asyncio.gather(*(one(i) for i in range(n)))


@pytest.mark.parametrize("trial", range(2))
def test_ten_identical_uploads_at_once_give_one_run_matching_its_file(tmp_path, trial):
    settings = Settings(data_dir=tmp_path / "data", auto_validate=False, upload_concurrency_per_token=N)  # all at once
    svc = Services(settings)
    try:
        token, _ = create_token(svc.catalog, "rig", ["read", "upload"])
        body = bench_csv(3000, seed=trial)
        answers = asyncio.run(_storm(create_app(settings, svc), token, body, N))
        codes = sorted(r.status_code for r in answers)
        assert codes == [200] * (N - 1) + [201], [r.text for r in answers if r.status_code >= 300]
        runs = {r.json()["run"]["id"] for r in answers}
        assert len(runs) == 1
        assert len({(r.json()["run"]["start_ns"], r.json()["run"]["mcap_bytes"]) for r in answers}) == 1
        assert catalog_matches_files(svc) == []  # start_ns, bytes and count are the file's
        assert len(list((settings.data_dir / "runs").glob("*.mcap"))) == 1
        assert len(list((settings.data_dir / "uploads").iterdir())) == 1
        assert list((settings.data_dir / "tmp").iterdir()) == []
    finally:
        svc.shutdown()


def test_identical_ingests_accepted_seconds_apart_converge_on_the_first_writer(tmp_path):
    """Ten threads ingest the same bytes, each accepted in another second (the default
    clock epoch differs): one run, written once, whose catalog row is its file's."""
    from concurrent.futures import ThreadPoolExecutor

    from mrlab.ingest.meta import RunMeta

    svc = Services(Settings(data_dir=tmp_path / "data", auto_validate=False))
    try:
        src = tmp_path / "bench.csv"
        src.write_bytes(bench_csv(3000))
        ups = [svc.ingestor.accept_path(src) for _ in range(N)]
        for i, up in enumerate(ups):
            up.accepted_ns -= i * 1_300_000_000  # 0, 1.3, 2.6 ... s earlier
        with ThreadPoolExecutor(N) as pool:
            results = list(pool.map(lambda up: svc.ingestor.ingest(up, RunMeta(rig="bench-a")), ups))
        assert sorted(r.created for r in results) == [False] * (N - 1) + [True]
        assert len({r.run_id for r in results}) == 1
        assert catalog_matches_files(svc) == []
        assert not (tmp_path / "data" / "quarantine").exists()  # nothing was written twice
    finally:
        svc.shutdown()
