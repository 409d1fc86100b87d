"""REST: POST /api/v1/reports (upload scope) runs the night and sets `regression`; GET
lists reports and serves each stored format; bad dates and formats are clear errors."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import pytest
from fastapi.testclient import TestClient

from mrlab.api.app import create_app
from mrlab.api.routes import reports
from mrlab.store.catalog.tokens import create_token


@pytest.fixture
def client(services):
    app = create_app(services.settings, services)
    app.include_router(reports.router)
    with TestClient(app) as c:
        yield c


@pytest.fixture
def tokens(services) -> dict[str, dict[str, str]]:
    out = {}
    for name, scopes in {"rig": ["read", "upload"], "reader": ["read"]}.items():
        bearer, _ = create_token(services.catalog, name, scopes)
        out[name] = {"Authorization": f"Bearer {bearer}"}
    return out


def test_post_then_read_every_format(client, tokens, seeded):
    assert client.post("/api/v1/reports", headers=tokens["reader"]).status_code == 403
    assert client.post("/api/v1/reports").status_code == 401
    r = client.post("/api/v1/reports", headers=tokens["rig"], params={"date": "2026-12-07", "workers": 1})
    assert r.status_code == 201, r.text
    body = r.json()
    assert body["regression"] is True and body["n_regressions"] == 1 and body["n_runs"] == 12
    assert [(g["run_id"], g["kind"]) for g in body["regressions"]] == [(seeded["bench-a"][5], "drift")]
    assert body["links"]["html"] == "/api/v1/reports/2026-12-07?format=html"

    listed = client.get("/api/v1/reports", headers=tokens["reader"]).json()["items"]
    assert [i["date"] for i in listed] == ["2026-12-07"] and listed[0]["regression"] is True
    html = client.get("/api/v1/reports/2026-12-07", headers=tokens["reader"])
    assert html.status_code == 200 and html.headers["content-type"].startswith("text/html")
    assert "Nightly validation report 2026-12-07" in html.text and "REGRESSION" in html.text
    js = client.get("/api/v1/reports/2026-12-07", headers=tokens["reader"], params={"format": "json"})
    assert js.headers["content-type"].startswith("application/json")
    assert json.loads(js.content)["summary"]["n_regressions"] == 1
    xml = client.get("/api/v1/reports/2026-12-07", headers=tokens["reader"], params={"format": "junit"})
    assert ET.fromstring(xml.content).find("testsuite").get("name") == "regressions"
    # without ?format=, the Accept header chooses; none acceptable: 406 naming the types
    by_accept = client.get("/api/v1/reports/2026-12-07", headers={**tokens["reader"], "Accept": "application/json"})
    assert json.loads(by_accept.content)["summary"]["n_regressions"] == 1 and by_accept.headers["vary"] == "Accept"
    assert client.get("/api/v1/reports/2026-12-07", headers={**tokens["reader"], "Accept": "application/xml"}
                      ).headers["content-type"].startswith("application/xml")
    refused = client.get("/api/v1/reports/2026-12-07", headers={**tokens["reader"], "Accept": "image/png"})
    assert refused.status_code == 406 and "text/html" in refused.json()["detail"]

    clean = client.post("/api/v1/reports", headers=tokens["rig"], params={"date": "2026-12-08", "format": "json"}).json()
    assert clean["regression"] is False and clean["n_runs"] == 0 and clean["formats"] == ["json"]
    missing = client.get("/api/v1/reports/2026-12-08", headers=tokens["reader"])  # html was not written
    assert missing.status_code == 404 and "json" in missing.json()["detail"]


def test_the_pi_opens_the_report_in_a_browser_with_the_token_once(client, tokens, seeded):
    """?token= logs the browser in (HttpOnly cookie, token gone from the address); the
    page's viewer links then open with that cookie."""
    assert client.post("/api/v1/reports", headers=tokens["rig"], params={"date": "2026-12-07", "workers": 1}).status_code == 201
    bearer = tokens["reader"]["Authorization"].split()[1]
    assert client.get("/api/v1/reports/2026-12-07").status_code == 401
    r = client.get("/api/v1/reports/2026-12-07", params={"token": bearer}, follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"].endswith("/api/v1/reports/2026-12-07")
    assert "HttpOnly" in r.headers["set-cookie"]
    page = client.get(r.headers["location"])
    assert page.status_code == 200 and "Nightly validation report 2026-12-07" in page.text
    link = f"/api/v1/runs/{seeded['bench-a'][5]}/viewer"
    assert link in page.text and client.get(link).status_code == 200  # the regression's viewer page


def test_bad_requests_are_problem_details(client, tokens, services):
    assert client.get("/api/v1/reports/2026-12-07", headers=tokens["reader"]).status_code == 404
    bad = client.get("/api/v1/reports/yesterday", headers=tokens["reader"])
    assert bad.status_code == 422 and "YYYY-MM-DD" in bad.json()["detail"]
    assert client.get("/api/v1/reports/2026-12-07", headers=tokens["reader"], params={"format": "pdf"}).status_code == 422
    r = client.post("/api/v1/reports", headers=tokens["rig"], params={"format": "html,pdf"})
    assert r.status_code == 422 and "pdf" in r.json()["detail"]
    r = client.post("/api/v1/reports", headers=tokens["rig"], params={"since": "last week"})
    assert r.status_code == 422 and "since" in r.json()["detail"]
    r = client.post("/api/v1/reports", headers=tokens["rig"], params={"spec": "v99"})
    assert r.status_code == 422 and "v99" in r.json()["detail"]
    assert client.get("/api/v1/reports", headers=tokens["reader"]).json()["items"] == []
