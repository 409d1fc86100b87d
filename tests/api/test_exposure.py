"""What the service lets out: the browser cookie is a signed, expiring session value (not
the token), HTML pages carry a CSP that still runs the viewer, the last admin token
cannot be revoked, no log line of a real `mrlab serve` holds a token."""

from __future__ import annotations

import base64
import hashlib
import re
import time

import pytest
from fastapi.testclient import TestClient

from mrlab.api import security, tickets
from mrlab.api.app import create_app
from mrlab.api.deps import SESSION_COOKIE


def bearer(headers: dict) -> str:
    return headers["Authorization"].split()[1]


def login(client, token: str):
    r = client.get(f"/api/v1/runs/nope/viewer?token={token}", follow_redirects=False)
    assert r.status_code == 303, r.text
    assert "token=" not in r.headers["location"]
    return r


def test_the_cookie_is_a_signed_expiring_session_not_the_token(client, tokens, services):
    tok = bearer(tokens["reader"])
    r = login(client, tok)
    cookie = r.headers["set-cookie"]
    value = re.search(rf"{SESSION_COOKIE}=([^;]+)", cookie).group(1)
    assert tok not in cookie and tok.split("_", 2)[2] not in cookie  # no bearer secret (it may hold "_") in the browser
    attrs = {a.strip().split("=")[0].lower() for a in cookie.split(";")[1:]}
    assert {"httponly", "max-age", "path", "samesite"} <= attrs and "secure" not in attrs  # plain http here
    assert re.search(r"(?i)samesite=strict", cookie)
    assert int(re.search(r"(?i)max-age=(\d+)", cookie).group(1)) == services.settings.cookie_max_age_s
    assert client.get("/api/v1/runs").status_code == 200  # the cookie authenticates GETs...
    assert client.post("/api/v1/simulations", json={"protocol": "penetration"}).status_code == 401  # ...never writes
    # tampered, expired, or of a revoked token: refused
    client.cookies.set(SESSION_COOKIE, value[:-2] + ("AA" if not value.endswith("AA") else "BB"))
    assert client.get("/api/v1/runs").status_code == 401
    token_id = tok.split("_")[1]
    old = tickets.issue_session(services.ticket_key, token_id, ttl_s=60, now_s=time.time() - 3600)
    client.cookies.set(SESSION_COOKIE, old)
    r = client.get("/api/v1/runs")
    assert r.status_code == 401 and "expired" in r.json()["detail"]
    client.cookies.set(SESSION_COOKIE, value)
    assert client.get("/api/v1/runs").status_code == 200
    assert client.delete(f"/api/v1/tokens/{token_id}", headers=tokens["admin"]).status_code == 204
    assert client.get("/api/v1/runs").status_code == 401


def test_the_cookie_is_secure_over_https_or_when_configured(services, tokens):
    with TestClient(create_app(services.settings, services), base_url="https://testserver") as c:
        assert "secure" in login(c, bearer(tokens["reader"])).headers["set-cookie"].lower()
    services.settings.cookie_secure = True  # behind a TLS-terminating proxy that speaks http to us
    with TestClient(create_app(services.settings, services)) as c:
        assert "secure" in login(c, bearer(tokens["reader"])).headers["set-cookie"].lower()


def test_the_last_admin_token_cannot_be_revoked(client, tokens):
    admins = [t for t in client.get("/api/v1/tokens", headers=tokens["admin"]).json() if "admin" in t["scopes"]]
    assert len(admins) == 1
    r = client.delete(f"/api/v1/tokens/{admins[0]['id']}", headers=tokens["admin"])
    assert r.status_code == 409 and r.headers["content-type"].startswith("application/problem+json")
    assert "last live admin" in r.json()["detail"]
    assert client.delete("/api/v1/tokens/admin", headers=tokens["admin"]).status_code == 409  # by name too
    new = client.post("/api/v1/tokens", headers=tokens["admin"], json={"name": "admin-2", "scopes": ["admin"]}).json()
    assert client.delete(f"/api/v1/tokens/{admins[0]['id']}", headers=tokens["admin"]).status_code == 204
    r = client.delete(f"/api/v1/tokens/{new['id']}", headers={"Authorization": f"Bearer {new['token']}"})
    assert r.status_code == 409  # now admin-2 is the last one


def test_every_response_refuses_framing_and_sniffing(client, tokens):
    for r in (client.get("/health"), client.get("/api/v1/runs", headers=tokens["reader"]), client.get("/api/v1/runs")):
        assert r.headers["x-frame-options"] == "DENY" and r.headers["x-content-type-options"] == "nosniff"
        assert r.headers["referrer-policy"] == "no-referrer"


def test_the_viewer_page_has_a_csp_that_admits_exactly_its_own_scripts(client, tokens):
    r = client.post("/api/v1/simulations", headers=tokens["rig"], json={"protocol": "penetration", "seed": 1})
    assert r.status_code == 201, r.text
    page = client.get(f"/api/v1/runs/{r.json()['run']['id']}/viewer", headers=tokens["reader"])
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    csp = dict(d.strip().split(" ", 1) for d in page.headers["content-security-policy"].split(";"))
    assert csp["frame-ancestors"] == "'none'" and csp["default-src"] == "'none'"
    script = csp["script-src"].split()
    assert "'wasm-unsafe-eval'" in script and "'self'" in script and "'unsafe-inline'" not in script
    assert "'unsafe-eval'" not in script
    inline = re.findall(r"<script>(.*?)</script>", page.text, re.S)
    assert len(inline) == 2
    for body in inline:
        assert "'sha256-" + base64.b64encode(hashlib.sha256(body.encode()).digest()).decode() + "'" in script
    assert "'self'" in csp["connect-src"]  # the recording and the wasm come from this origin


def test_a_large_html_page_passes_through(client):
    """An HTML body larger than the middleware reads is sent as it is, with a policy that
    runs no inline script."""
    from starlette.applications import Starlette
    from starlette.responses import HTMLResponse
    from starlette.routing import Route

    big = "<script>x()</script>" + "a" * (security.MAX_PAGE_BYTES + 10)
    app = Starlette(routes=[Route("/", lambda req: HTMLResponse(big))])
    app.add_middleware(security.SecurityHeaders)
    with TestClient(app) as c:
        r = c.get("/")
    assert r.text == big and "sha256-" not in r.headers["content-security-policy"]


@pytest.mark.parametrize("line,secret", [
    ('127.0.0.1:5 - "GET /api/v1/runs/x/viewer?token=mrlab_0123456789ab_S3cr3tS3cr3tS3cr3t HTTP/1.1" 303', "S3cr3t"),
    ('"WebSocket /api/v1/sessions/x/stream?rate_hz=20&token=mrlab_0123456789ab_abcdefghijklmnop" [accepted]', "abcdefgh"),
    ("GET /api/v1/runs/x/recording.rrd?kind=a&ticket=abc.123.SIGSIGSIG HTTP/1.1", "SIGSIG"),
    ("Authorization: Bearer mrlab_0123456789ab_zzzzzzzzzzzzzzzzzzzz", "zzzzzzzz"),
])
def test_redaction_removes_every_secret_form(line, secret):
    out = security.redact(line)
    assert secret not in out and security.REDACTED in out
