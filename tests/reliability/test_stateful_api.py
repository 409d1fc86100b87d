"""Stateful fuzzing (schemathesis): sequences of calls that feed one response into the
next request (a run id from an upload into its topics, PATCH, validate, rrd; a session id
into stop and e-stop; a token id into revoke), over links schemathesis infers from the
OpenAPI document. Whatever the sequence, no call answers 5xx.

The 5xx check is made on the record of every answer after the run, not inside hypothesis:
the service's state carries over from one example to the next (an upload repeated is
"already stored", so its link is not followed), and hypothesis, replaying an example to
shrink it, then meets a different rule set and reports FlakyStrategyDefinition instead of
the answer that went wrong."""

from __future__ import annotations

from hypothesis import HealthCheck, settings
from hypothesis.errors import FlakyStrategyDefinition

from tests.fuzz_target import fuzz_target

_services, _bearer, schema = fuzz_target("mrlab-stateful-")
_answered: list[tuple[str, int]] = []  # (operation, status) of every call made
_server_errors: list[str] = []  # every 5xx, with its request and body
_unauthorized: list[str] = []  # every 401 refusing the admin bearer, with the header sent (it is never revoked here)
# what a 401 about the Authorization header says (store/catalog/tokens.authenticate); a viewer
# ticket's 401, or a page's refusing a fuzzed `?token=`, is an answer to that, not to the bearer
_BEARER_REFUSED = ("missing bearer token", "malformed Authorization header", "malformed token", "unknown or revoked token")


class Workflow(schema.as_state_machine()):  # type: ignore[misc]
    """Every call carries the admin token; a 5xx anywhere in a sequence fails it."""

    def before_call(self, case):
        # on the case itself as well as in the call's keyword arguments: one fresh-clone run saw
        # every call answered 401 "missing bearer token" (not reproduced since); whichever way
        # schemathesis merges the two, the header reaches the app
        case.headers = {**(case.headers or {}), "Authorization": f"Bearer {_bearer}"}
        if case.method == "DELETE" and case.path.startswith("/api/v1/tokens/") and \
                (case.path_parameters or {}).get("token_id") in (_bearer.split("_")[1], "fuzz"):
            case.path_parameters = {"token_id": "tok_not_ours"}  # revoking the caller's own token ends the run

    def get_call_kwargs(self, case):
        return {"headers": {"Authorization": f"Bearer {_bearer}"}}

    def validate_response(self, response, case, **kwargs):
        _answered.append((f"{case.method} {case.path}", response.status_code))
        own_credential = {"token", "ticket"} & set(case.query or {})  # a page's ?token=, a viewer's ?ticket=
        if response.status_code == 401 and not own_credential and any(w in response.text for w in _BEARER_REFUSED):
            sent = response.request.headers.get("Authorization", "")
            _unauthorized.append(f"{case.method} {case.formatted_path}: sent {sent[:14]!r}..., {response.text[:200]}")
        if response.status_code >= 500:
            _server_errors.append(f"{case.method} {case.formatted_path}: {response.status_code} {response.text[:500]}")

    def teardown(self):
        for info in _services.sessions.list():
            try:
                _services.sessions.stop(info.id)
            except Exception:  # already ended: nothing to stop
                pass


def test_no_call_sequence_answers_5xx():
    assert len(Workflow.bundles) >= 10  # the links were inferred: runs, sessions, tokens, jobs
    TestCase = Workflow.TestCase
    TestCase.settings = settings(max_examples=25, stateful_step_count=8, deadline=None,
                                 suppress_health_check=list(HealthCheck))
    try:
        TestCase().runTest()
    except FlakyStrategyDefinition:
        pass  # the sequences ran; replaying one met the service in another state (see above)
    assert not _server_errors, "\n".join(_server_errors)
    assert not _unauthorized, "\n".join(_unauthorized[:10])  # the admin bearer reached every call and was accepted
    chained = {op for op, status in _answered if "{" in op and status < 400}
    assert len(_answered) >= 30 and chained, _answered  # sequences ran, ids flowed into paths
