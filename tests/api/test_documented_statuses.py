"""Every status a route answers is one its OpenAPI operation documents (schemathesis
over every operation, bad and good requests, as an admin and without a token), and every
`*_at` time in a response carries its zone (RFC 3339)."""

from __future__ import annotations

import re
import tempfile
from pathlib import Path

import schemathesis
from hypothesis import HealthCheck, settings

from mrlab.api.app import create_app
from mrlab.service import Services
from mrlab.settings import Settings
from mrlab.store.catalog.tokens import create_token
from tests.helpers import bench_csv

_tmp = Path(tempfile.mkdtemp(prefix="mrlab-status-"))
_settings = Settings(data_dir=_tmp / "data", auto_validate=False)
_services = Services(_settings)
_bearer, _ = create_token(_services.catalog, "fuzz", ["admin"])
_csv = _tmp / "seed.csv"
_csv.write_bytes(bench_csv(300))
from mrlab.ingest.meta import RunMeta  # noqa: E402

_services.ingest_now(_services.ingestor.accept_path(_csv), RunMeta(rig="rig-a"))
app = create_app(_settings, _services)
schema = schemathesis.openapi.from_asgi("/openapi.json", app)
RFC3339 = re.compile(r"^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d(\.\d+)?(Z|[+-]\d\d:\d\d)$")


def _times(value, path=""):
    if isinstance(value, dict):
        for k, v in value.items():
            if k.endswith("_at") and isinstance(v, str):
                yield f"{path}.{k}", v
            yield from _times(v, f"{path}.{k}")
    elif isinstance(value, list):
        for i, v in enumerate(value[:20]):
            yield from _times(v, f"{path}[{i}]")


@schema.parametrize()
@settings(max_examples=4, deadline=None, suppress_health_check=list(HealthCheck))
def test_every_answered_status_is_documented(case):
    if case.method.upper() != case.operation.method.upper():
        return  # schemathesis' unsupported-method probe (TRACE...): 405 belongs to no operation
    documented = set(case.operation.definition.raw["responses"])
    for headers in ({"Authorization": f"Bearer {_bearer}"}, {}):
        response = case.call(headers=headers)
        where = f"{case.method} {case.formatted_path}"
        assert str(response.status_code) in documented, f"{where}: {response.status_code} not in {sorted(documented)}: {response.text[:300]}"
        ctype = response.headers.get("content-type") or ""
        ctype = ctype[0] if isinstance(ctype, list) else ctype
        if ctype.startswith("application/json"):
            for field, value in _times(response.json()):
                assert RFC3339.match(value), f"{where}: {field} = {value!r} has no zone"
