"""Bad session requests and commands are 422 problem details naming the field, never a
5xx; a revoked token loses its open WebSocket within a second."""

from __future__ import annotations

import json
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from starlette.websockets import WebSocketDisconnect

BASE = {"adapter": "sim", "mode": {"mode": "digital"}, "duration_s": 5, "rate_hz": 500}

BAD_REQUESTS = [
    ({"protocol": "no_such_protocol"}, "protocol"),
    ({"adapter": "udp:nohost"}, "adapter"),
    ({"adapter": "udp:127.0.0.1:99999"}, "adapter"),
    ({"adapter": "serial:"}, "adapter"),
    ({"adapter": "serial:/dev/ttyUSB0@fast"}, "adapter"),
    ({"adapter": "tcp:1.2.3.4:5"}, "adapter"),
    ({"igtl": "nohost"}, "igtl"),
    ({"igtl": "localhost:port/Needle"}, "igtl"),
    ({"protocol": "staircase", "protocol_options": {"no_such_option": 1.0}}, "protocol_options.no_such_option"),
    ({"rate_hz": 5e-324}, "rate_hz"),
    ({"rate_hz": 0.05}, "rate_hz"),
    ({"rate_hz": 50}, "rate_hz"),  # the model takes it; the simulator's loop range (100-5000 Hz) does not
    ({"rate_hz": 1e9}, "rate_hz"),
    ({"duration_s": 1e300}, "duration_s"),
    ({"seed": -1}, "seed"),
    ({"heartbeat_timeout_s": -1}, "heartbeat_timeout_s"),
    ({"protocol": "staircase", "duration_s": None, "rate_hz": 5000, "protocol_options": {"duration_s": 1e6}},
     "protocol_options.duration_s"),
]


def problem(r, status: int = 422) -> dict:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    return r.json()


@pytest.mark.parametrize("patch,field", BAD_REQUESTS, ids=[f for _, f in BAD_REQUESTS])
def test_a_bad_session_request_is_a_422_naming_the_field(client, tokens, patch, field):
    r = client.post("/api/v1/sessions", headers=tokens["driver"], json={**BASE, **patch})
    body = problem(r)
    assert body["field"] == field, body
    assert client.get("/api/v1/sessions", headers=tokens["driver"]).json() == []  # nothing started


@pytest.mark.parametrize("raw", ['{"rate_hz": NaN}', '{"rate_hz": Infinity}', '{"duration_s": -Infinity}',
                                 '{"protocol_options": {"step_psi": NaN}, "protocol": "staircase"}'])
def test_non_finite_numbers_in_a_request_are_422(client, tokens, raw):
    r = client.post("/api/v1/sessions", headers={**tokens["driver"], "Content-Type": "application/json"}, content=raw)
    assert problem(r)["field"] in ("rate_hz", "duration_s", "protocol_options.step_psi")


@pytest.fixture
def running(client, tokens):
    r = client.post("/api/v1/sessions", headers=tokens["driver"], json={**BASE, "duration_s": 60, "heartbeat_timeout_s": 0})
    assert r.status_code == 201, r.text
    sid = r.json()["id"]
    yield sid
    client.post(f"/api/v1/sessions/{sid}/stop", headers=tokens["driver"])


@pytest.mark.parametrize("raw,field", [('{"line3_pa": -Infinity}', "line3_pa"), ('{"line1_pa": NaN}', "line1_pa"),
                                       ('{"q1_m": Infinity}', "q1_m"), ('{"speed_m_s": NaN}', "speed_m_s")])
def test_non_finite_commands_are_422(client, tokens, running, raw, field):
    r = client.post(f"/api/v1/sessions/{running}/command", headers={**tokens["driver"], "Content-Type": "application/json"},
                    content=raw)
    assert problem(r)["field"] == field


@pytest.mark.parametrize("cmd", [{"line3_pa": 1e308}, {"line2_pa": -1e308}, {"q2_m": 1e308}, {"z_m": -1e300},
                                 {"q1_m": 0.001, "speed_m_s": 1e308}, {"speed_m_s": -1.0}])
def test_huge_commands_are_refused_by_the_limits(client, tokens, running, cmd):
    r = client.post(f"/api/v1/sessions/{running}/command", headers=tokens["driver"], json=cmd)
    body = problem(r)
    assert body["type"].endswith("/command-refused") and body["detail"]
    assert client.get(f"/api/v1/sessions/{running}", headers=tokens["driver"]).json()["status"] == "running"


def test_non_finite_commands_over_the_websocket_are_errors_not_crashes(client, tokens, running):
    token = tokens["driver"]["Authorization"].split()[1]
    with client.websocket_connect(f"/api/v1/sessions/{running}/stream?token={token}") as ws:
        ws.send_text('{"type": "command", "command": {"line3_pa": -Infinity}}')
        ws.send_text('{"type": "command", "command": {"line3_pa": 1e308}}')
        ws.send_json({"type": "heartbeat"})
        seen = []
        while len(seen) < 3:
            msg = ws.receive_json()
            if msg["type"] in ("error", "ack"):
                seen.append(msg)
    assert [m["type"] for m in seen] == ["error", "error", "ack"], seen
    assert client.get(f"/api/v1/sessions/{running}", headers=tokens["driver"]).json()["status"] == "running"


def test_a_revoked_token_loses_its_open_websocket_within_a_second(client, tokens, services, running):
    from mrlab.store.catalog.tokens import create_token

    bearer, row = create_token(services.catalog, "operator-b", ["drive"])
    with client.websocket_connect(f"/api/v1/sessions/{running}/stream?token={bearer}") as ws:
        ws.send_json({"type": "heartbeat"})
        while ws.receive_json()["type"] != "ack":
            pass
        assert client.delete(f"/api/v1/tokens/{row.id}", headers=tokens["admin"]).status_code == 204
        t0 = time.monotonic()
        ws.send_json({"type": "command", "command": {"q1_m": 0.004}})  # must never be applied
        got = []
        with pytest.raises(WebSocketDisconnect) as closed:
            while True:
                got.append(ws.receive_json())
        waited = time.monotonic() - t0
    assert closed.value.code == 4401 and waited < 1.0, (closed.value.code, waited)
    assert not [m for m in got if m["type"] == "ack"], got
    assert any(m["type"] == "error" and "revoked" in m["detail"] for m in got), got
    r = client.post(f"/api/v1/sessions/{running}/command", headers={"Authorization": f"Bearer {bearer}"},
                    json={"q1_m": 0.004})
    assert r.status_code == 401


# ---------------------------------------------------------------- property tests
finite = st.floats(allow_nan=False, allow_infinity=False)
anything = st.one_of(st.none(), st.booleans(), st.integers(-10**20, 10**20), st.floats(), st.text(max_size=30),
                     st.lists(st.integers(), max_size=3), st.dictionaries(st.text(max_size=8), st.floats(), max_size=3))
request_fields = {
    "adapter": st.one_of(st.sampled_from(["sim", "udp:nohost", "udp:127.0.0.1:9", "serial:", "udp::", "x"]),
                         st.text(max_size=20)),
    "protocol": st.one_of(st.none(), st.sampled_from(["staircase", "penetration", "chirp", "nope"]), st.text(max_size=10)),
    "protocol_options": st.dictionaries(st.sampled_from(["duration_s", "step_psi", "osc_amplitude_m", "x", ""]),
                                        st.one_of(st.floats(), st.text(max_size=5)), max_size=3),
    "rate_hz": st.one_of(st.floats(), st.integers(-5, 10**6), st.sampled_from([5e-324, 100, 500, 5000])),
    "duration_s": st.one_of(st.none(), st.floats(), st.sampled_from([0.2, 0.5])),
    "seed": st.one_of(st.integers(-2**40, 2**40), st.text(max_size=3)),
    "igtl": st.one_of(st.none(), st.text(max_size=30), st.sampled_from(["h:1", "h:0/x", ":5", "h:65536"])),
    "heartbeat_timeout_s": st.one_of(st.none(), st.floats()),
    "watchdog_stop_after_s": st.one_of(st.none(), st.floats()),
    "tubing_length_m": st.one_of(finite, st.floats()),
    "mode": st.one_of(st.none(), st.fixed_dictionaries({}, optional={
        "mode": st.sampled_from(["manual", "digital", "hybrid", "collaborative", "other"]),
        "sources": st.one_of(st.none(), st.dictionaries(st.sampled_from(["q1", "q2", "z", "w"]),
                                                        st.sampled_from(["human", "motor", "both", "x"]))),
        "collaborative": st.fixed_dictionaries({}, optional={k: st.one_of(st.floats(), st.booleans()) for k in (
            "penetration_hz", "penetration_amplitude_m", "virtual_fixture", "sigma_pa", "angle_feedback_at_s",
            "angle_limit_rad")})}), anything),
    "realtime_priority": st.one_of(st.none(), st.integers(-5, 200)),
    "unknown_field": anything,
}
command_fields = {k: st.one_of(st.none(), st.floats(), st.integers(-10**30, 10**30), st.text(max_size=4))
                  for k in ("q1_m", "q2_m", "z_m", "speed_m_s", "line1_pa", "line2_pa", "line3_pa")}
command_fields |= {"angle_feedback": st.one_of(st.none(), st.booleans(), st.integers()), "clear_fault": anything,
                   "other": anything}


def dumps(body) -> str:
    return json.dumps(body, allow_nan=True)  # NaN and Infinity as JSON tokens: clients send them


@settings(max_examples=120, deadline=None, suppress_health_check=list(HealthCheck))
@given(body=st.fixed_dictionaries({}, optional=request_fields))
def test_no_session_request_is_a_5xx(client, tokens, body):
    h = {**tokens["driver"], "Content-Type": "application/json"}
    r = client.post("/api/v1/sessions", headers=h, content=dumps(body))
    assert r.status_code in (201, 409, 422, 503), (r.status_code, r.text, body)
    if r.status_code != 201:
        assert r.json()["detail"]
        if r.status_code == 422:
            assert r.json().get("field") or r.json()["type"].endswith("/command-refused"), r.json()
    else:
        stopped = client.post(f"/api/v1/sessions/{r.json()['id']}/estop", headers=tokens["driver"])
        assert stopped.status_code in (200, 409), stopped.text


@settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck))
@given(body=st.fixed_dictionaries({}, optional=command_fields))
def test_no_command_is_a_5xx(client, tokens, running, body):
    h = {**tokens["driver"], "Content-Type": "application/json"}
    r = client.post(f"/api/v1/sessions/{running}/command", headers=h, content=dumps(body))
    assert r.status_code in (204, 422), (r.status_code, r.text, body)
    if r.status_code == 422:
        assert r.json()["detail"]
