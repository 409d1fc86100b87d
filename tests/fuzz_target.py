"""One service for schemathesis to fuzz: a fresh data folder, an admin token and one
ingested run, behind the app's own OpenAPI document (shared by the fuzzing modules)."""

from __future__ import annotations

import tempfile
from pathlib import Path

import schemathesis

from mrlab.api.app import create_app
from mrlab.ingest.meta import RunMeta
from mrlab.services import Services, jobs
from mrlab.settings import Settings
from mrlab.store.catalog.tokens import create_token
from tests.helpers import bench_csv


def fuzz_target(prefix: str, rows: int = 500):
    """(services, admin bearer, schemathesis schema) over a service holding one run."""
    tmp = Path(tempfile.mkdtemp(prefix=prefix))
    settings = Settings(data_dir=tmp / "data", auto_validate=False)
    services = Services(settings)
    bearer, _ = create_token(services.catalog, "fuzz", ["admin"])
    csv = tmp / "seed.csv"
    csv.write_bytes(bench_csv(rows))
    services.ingest_now(services.ingestor.accept_path(csv), RunMeta(rig="rig-a"))
    _queue_simulations_only(services)
    app = create_app(settings, services)  # /openapi.json needs a read token like every route but /health
    return services, bearer, schemathesis.openapi.from_asgi("/openapi.json", app,
                                                            headers={"Authorization": f"Bearer {bearer}"})


def _queue_simulations_only(services: Services) -> None:
    """Reproduce and fit jobs the fuzzer queues end at once, unrun: each would simulate for
    minutes in this test process (seven ran on past the end of one stateful run), and
    the fuzzing checks the answers to the requests, not the simulator (tests/reproduce has it)."""
    run_body = services._run_job_body

    def body(job):
        if job.kind in ("reproduce", "fit"):
            jobs.finish(services.catalog, job.id, "failed",
                        error=jobs.JobError("not_run", "the fuzzing service runs no simulations"))
            return []
        return run_body(job)

    services._run_job_body = body
