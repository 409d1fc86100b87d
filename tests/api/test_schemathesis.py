"""Property-based fuzzing of every route from the OpenAPI document (schemathesis):
whatever the generated request, no route answers 5xx."""

from __future__ import annotations

from hypothesis import HealthCheck, settings

from tests.fuzz_target import fuzz_target

_services, _bearer, schema = fuzz_target("mrlab-fuzz-")


@schema.parametrize()
@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
def test_no_route_answers_5xx(case):
    response = case.call(headers={"Authorization": f"Bearer {_bearer}"})
    assert response.status_code < 500, f"{case.method} {case.formatted_path}: {response.status_code} {response.text[:500]}"
