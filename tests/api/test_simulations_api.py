"""POST /api/v1/simulations stores a simulated run with the same topics as a bench log,
marked simulated, and validates it when auto-validation is on."""

from __future__ import annotations


def test_simulated_virtual_fixture_run_is_catalogued_and_validated(auto_client, tokens):
    r = auto_client.post("/api/v1/simulations", headers=tokens["rig"],
                         json={"protocol": "virtual_fixture", "tubing_length_ft": 30, "seed": 1, "tags": ["ci"]})
    assert r.status_code == 201, r.text
    body = r.json()  # the shape of every reply that creates a run, as POST /runs
    assert body["created"] is True and body["warnings"] == [] and r.headers["Location"].endswith(body["run"]["id"])
    run = body["run"]
    assert run["source"] == "simulation" and run["simulated"] is True and run["rig"] == "sim"
    assert run["kind"] == "virtual_fixture" and run["tags"] == ["ci"]
    topics = {c["topic"] for c in run["channels"]}
    assert {"/slave/actuators", "/master/human/actuators", "/master/motor/actuators", "/lines/pressure",
            "/controller/state", "/events"} <= topics
    assert run["metadata"]["protocol"] == "virtual_fixture"
    v = auto_client.get(f"/api/v1/runs/{run['id']}/verdicts", headers=tokens["reader"]).json()
    assert v["latest"] is not None
    fixture = [x for x in v["latest"]["verdicts"] if x["check_id"].startswith("virtual_fixture.")]
    assert fixture and all("C2" in x["spec_ids"] for x in fixture)


def test_unknown_protocol_is_422(auto_client, tokens):
    r = auto_client.post("/api/v1/simulations", headers=tokens["rig"], json={"protocol": "juggle"})
    assert r.status_code == 422 and r.json()["field"] == "protocol"
    assert auto_client.post("/api/v1/simulations", headers=tokens["reader"], json={"protocol": "chirp"}).status_code == 403
