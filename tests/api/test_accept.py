"""Accept negotiation where a route has more than one representation (a report: HTML,
JSON, JUnit XML; a topic window: JSON, CSV, Arrow): `?format=` wins, else the best type the
client accepts; a client that accepts none gets 406 problem details naming them."""

from __future__ import annotations

import io

import pytest

from mrlab.api.negotiation import negotiate, quality
from mrlab.errors import NotAcceptable
from tests.helpers import bench_csv

OFFERED = {"json": "application/json", "csv": "text/csv", "arrow": "application/vnd.apache.arrow.stream"}


def test_quality_and_choice():
    assert quality("text/csv;q=0.5, */*;q=0.1", "text/csv") == 0.5
    assert quality("text/*;q=0.3, */*;q=0.1", "text/csv") == 0.3
    assert quality("text/html", "text/csv") == 0.0
    assert quality("*/*", "application/json") == 1.0
    assert quality("text/csv;q=0", "text/csv") == 0.0 and quality("text/csv;q=x", "text/csv") == 0.0
    assert negotiate(None, OFFERED) == "json" and negotiate("", OFFERED) == "json"
    assert negotiate("*/*", OFFERED) == "json"  # ties: the route's order
    assert negotiate("text/csv, application/json;q=0.9", OFFERED) == "csv"
    assert negotiate("application/vnd.apache.arrow.stream", OFFERED) == "arrow"
    assert negotiate("text/*", OFFERED) == "csv"
    assert negotiate("text/csv", OFFERED, chosen="csv") == "csv"
    with pytest.raises(NotAcceptable) as e:
        negotiate("image/png", OFFERED)
    assert e.value.fields["field"] == "accept"
    with pytest.raises(NotAcceptable):
        negotiate("text/csv", OFFERED, chosen="json")


def test_topic_window_negotiates(client, tokens):
    files = {"file": ("run.csv", io.BytesIO(bench_csv(300)), "text/csv")}
    run_id = client.post("/api/v1/runs", headers=tokens["rig"], files=files, data={"rig": "rig-a"}).json()["run"]["id"]
    url = f"/api/v1/runs/{run_id}/topics/slave/actuators"
    r = client.get(url, headers={**tokens["reader"], "Accept": "text/csv"})
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv") and r.text.startswith("t_s")
    assert r.headers["vary"] == "Accept"
    r = client.get(url, headers={**tokens["reader"], "Accept": "application/json"})
    assert r.status_code == 200 and r.json()["topic"] == "/slave/actuators"
    r = client.get(url, headers={**tokens["reader"], "Accept": "image/png"})
    assert r.status_code == 406 and r.headers["content-type"] == "application/problem+json"
    assert "text/csv" in r.json()["detail"] and r.json()["status"] == 406
    r = client.get(url + "?format=csv", headers={**tokens["reader"], "Accept": "application/json"})
    assert r.status_code == 406 and r.json()["field"] == "format"
    r = client.get(url + "?format=csv", headers={**tokens["reader"], "Accept": "text/html, */*;q=0.8"})  # a browser
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
