"""Live sessions over the API on the simulator: each mode runs, streams over the
WebSocket, takes commands and heartbeats, and becomes a validated run when it ends."""

from __future__ import annotations

import time

import pytest


def wait_run(client, headers, sid, timeout_s=60.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        r = client.get(f"/api/v1/sessions/{sid}/run", headers=headers)
        if r.status_code == 200:
            return client.get(r.json()["links"]["run"], headers=headers).json()
        time.sleep(0.1)
    raise AssertionError(f"session {sid} did not become a run")


def wait_verdict(client, headers, run: dict, timeout_s=60.0) -> dict:
    """The run once validated (the service validates it just after cataloguing it)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        got = client.get(run["links"]["self"], headers=headers).json()
        if got["verdict"] is not None:
            return got
        time.sleep(0.1)
    raise AssertionError(f"run {run['id']} was not validated")


MODES = [
    ("manual", {"mode": "manual"}, None),
    ("digital", {"mode": "digital"}, None),
    ("hybrid", {"mode": "hybrid", "sources": {"q1": "motor", "q2": "human", "z": "human"}}, None),
    ("penetration", {"mode": "collaborative", "collaborative": {"penetration_hz": 20}}, None),
    ("virtual_fixture", {"mode": "collaborative", "collaborative": {"virtual_fixture": True}}, "virtual_fixture"),
    ("angle_feedback", {"mode": "collaborative", "collaborative": {"angle_feedback_at_s": 0.5}}, None),
]


@pytest.mark.parametrize("name,mode,protocol", MODES, ids=[m[0] for m in MODES])
def test_a_session_of_each_mode_becomes_a_run(auto_client, tokens, name, mode, protocol):
    client = auto_client
    drive = {**tokens["driver"]}
    body = {"adapter": "sim", "mode": mode, "protocol": protocol, "duration_s": 1.5, "rate_hz": 500}
    r = client.post("/api/v1/sessions", headers=drive, json=body)
    assert r.status_code == 201, r.text
    info = r.json()
    assert info["simulated"] is True and info["mode"]["mode"] == mode["mode"]
    if protocol is None:
        assert client.post(f"/api/v1/sessions/{info['id']}/command", headers=drive,
                           json={"q1_m": 0.002, "speed_m_s": 0.01}).status_code == 204
    run = wait_run(client, tokens["admin"], info["id"])
    assert run["source"] == "session" and run["simulated"] is True
    assert {c["topic"] for c in run["channels"]} >= {"/slave/actuators", "/lines/pressure", "/controller/state"}
    assert run["metadata"]["mode"] == mode["mode"]
    run = wait_verdict(client, tokens["admin"], run)
    assert run["verdict"] in ("pass", "fail", "inconclusive") and run["spec_version"]


def test_websocket_streams_samples_and_takes_heartbeats_and_commands(client, tokens, services):
    drive = tokens["driver"]
    r = client.post("/api/v1/sessions", headers=drive,
                    json={"adapter": "sim", "mode": {"mode": "digital"}, "duration_s": 3, "rate_hz": 500,
                          "heartbeat_timeout_s": 2.0})
    sid = r.json()["id"]
    token = drive["Authorization"].split()[1]
    got = {"samples": 0, "ack": 0, "error": 0}
    with client.websocket_connect(f"/api/v1/sessions/{sid}/stream?token={token}&rate_hz=20") as ws:
        ws.send_json({"type": "heartbeat"})
        ws.send_json({"type": "command", "command": {"q1_m": 0.001}})
        ws.send_json({"type": "command", "command": {"q1_m": 5.0}})  # beyond the stroke: refused
        for _ in range(200):
            msg = ws.receive_json()
            if msg["type"] == "samples":
                # a message may carry only new events (the loop's scheduling notice, a refused command)
                assert "slave_q1" in msg["signals"] and (len(msg["t_s"]) >= 1 or msg["events"])
                if not msg["t_s"]:
                    continue
            got[msg["type"]] = got.get(msg["type"], 0) + 1
            if msg["type"] == "error":
                assert "q1" in msg["detail"] or "stroke" in msg["detail"]
            if msg["type"] == "end" or got["samples"] >= 10 and got["ack"] >= 2 and got["error"] >= 1:
                break
    assert got["samples"] >= 10 and got["ack"] >= 2 and got["error"] >= 1
    stopped = client.post(f"/api/v1/sessions/{sid}/stop", headers=drive).json()
    assert stopped["status"] in ("stopped", "estopped")
    wait_run(client, tokens["admin"], sid)


def test_driving_needs_the_drive_scope_and_estop_stops(client, tokens):
    body = {"adapter": "sim", "mode": {"mode": "digital"}, "duration_s": 30, "rate_hz": 500}
    assert client.post("/api/v1/sessions", headers=tokens["rig"], json=body).status_code == 403
    r = client.post("/api/v1/sessions", headers=tokens["driver"], json=body)
    sid = r.json()["id"]
    again = client.post("/api/v1/sessions", headers=tokens["driver"], json=body)
    assert again.status_code == 409  # one robot, one session
    assert client.post(f"/api/v1/sessions/{sid}/estop", headers=tokens["rig"]).status_code == 403
    e = client.post(f"/api/v1/sessions/{sid}/estop", headers=tokens["driver"]).json()
    assert e["status"] == "estopped"
    run = wait_run(client, tokens["admin"], sid)
    assert run["metadata"].get("status") == "estopped"


def test_hardware_that_does_not_answer_falls_back_only_when_allowed(client, tokens):
    body = {"adapter": "udp:127.0.0.1:9", "mode": {"mode": "digital"}, "duration_s": 1, "rate_hz": 500}
    r = client.post("/api/v1/sessions", headers=tokens["driver"], json=body)
    assert r.status_code == 503, r.text
    r = client.post("/api/v1/sessions", headers=tokens["driver"], json={**body, "allow_sim_fallback": True})
    assert r.status_code == 201 and r.json()["simulated"] is True and r.json()["fallback_reason"]
    wait_run(client, tokens["admin"], r.json()["id"])


def test_penetration_protocol_runs_live_to_completion_and_is_validated(auto_client, tokens):
    """C1 as the simulator runs it (20 Hz, 6 mm motor master reference on the 45 mm/s
    push): accepted by the limits, run to the protocol's end, catalogued and validated."""
    client = auto_client
    r = client.post("/api/v1/sessions", headers=tokens["driver"], json={"adapter": "sim", "protocol": "penetration",
                                                                      "heartbeat_timeout_s": 0})  # no operator client
    assert r.status_code == 201, r.text
    info = r.json()
    assert info["mode"]["mode"] == "collaborative" and info["duration_s"] == 4.0
    run = wait_run(client, tokens["admin"], info["id"])
    assert run["kind"] == "penetration" and run["metadata"]["protocol"] == "penetration"
    assert run["metadata"]["status"] == "stopped"
    assert run["metadata"]["stop_reason"] in ("duration reached", "protocol complete")
    assert float(run["metadata"]["duration_s"]) > 3.0  # cycles run (a loaded machine skips some)
    run = wait_verdict(client, tokens["admin"], run)
    assert run["verdict"] in ("pass", "fail", "inconclusive")
    verdicts = client.get(run["links"]["verdicts"], headers=tokens["admin"]).json()
    assert verdicts["latest"]["kind"] == "penetration" and verdicts["verdict"] == run["verdict"]


def test_a_protocol_beyond_the_limits_is_refused_with_its_reason(client, tokens):
    body = {"adapter": "sim", "protocol": "penetration", "protocol_options": {"osc_amplitude_m": 0.03}}
    r = client.post("/api/v1/sessions", headers=tokens["driver"], json=body)
    assert r.status_code == 422, r.text
    assert "superposed reference would move the motor master" in r.json()["detail"]
