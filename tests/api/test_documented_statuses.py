"""Every status a route answers is one its OpenAPI operation documents (schemathesis
over every operation, bad and good requests, as an admin and without a token), and every
`*_at` time in a response carries its zone (RFC 3339)."""

from __future__ import annotations

import re

from hypothesis import HealthCheck, settings

from tests.fuzz_target import fuzz_target

_services, _bearer, schema = fuzz_target("mrlab-status-", rows=300)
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
