"""The exported OpenAPI document in api/ is current, and every route but health needs a token."""

from __future__ import annotations

import json
from pathlib import Path

from mrlab.api.app import create_app
from mrlab.settings import Settings

ROOT = Path(__file__).resolve().parents[2]


def test_exported_openapi_is_current(tmp_path):
    doc = create_app(Settings(data_dir=tmp_path)).openapi()
    committed = json.loads((ROOT / "api" / "openapi.json").read_text())
    assert committed == json.loads(json.dumps(doc)), "api/openapi.json is stale: run `make openapi`"


def test_every_route_except_health_is_guarded(client):
    app = client.app
    for route in app.routes:
        path = getattr(route, "path", "")
        methods = getattr(route, "methods", None) or set()
        if not path.startswith("/api/") or "{" in path and "GET" not in methods and "POST" not in methods:
            continue
        for method in methods - {"HEAD", "OPTIONS"}:
            url = path.replace("{run_id}", "run_x").replace("{job_id}", "job_x").replace("{token_id}", "t").replace(
                "{topic}", "a/b").replace("{session_id}", "s").replace("{date}", "2026-01-01")
            r = client.request(method, url)
            assert r.status_code == 401, (method, path, r.status_code)
