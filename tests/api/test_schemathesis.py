"""Property-based fuzzing of every route from the OpenAPI document (schemathesis):
whatever the generated request, no route answers 5xx."""

from __future__ import annotations

import tempfile
from pathlib import Path

import schemathesis
from hypothesis import HealthCheck, settings

from mrlab.api.app import create_app
from mrlab.service import Services
from mrlab.settings import Settings
from mrlab.store.catalog.tokens import create_token
from tests.helpers import bench_csv

_tmp = Path(tempfile.mkdtemp(prefix="mrlab-fuzz-"))
_settings = Settings(data_dir=_tmp / "data", auto_validate=False)
_services = Services(_settings)
_bearer, _ = create_token(_services.catalog, "fuzz", ["admin"])
_csv = _tmp / "seed.csv"
_csv.write_bytes(bench_csv(500))
from mrlab.ingest.meta import RunMeta  # noqa: E402

_services.ingest_now(_services.ingestor.accept_path(_csv), RunMeta(rig="rig-a"))
app = create_app(_settings, _services)
schema = schemathesis.openapi.from_asgi("/openapi.json", app)


@schema.parametrize()
@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
def test_no_route_answers_5xx(case):
    response = case.call(headers={"Authorization": f"Bearer {_bearer}"})
    assert response.status_code < 500, f"{case.method} {case.formatted_path}: {response.status_code} {response.text[:500]}"
