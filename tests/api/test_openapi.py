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
    import re

    paths = client.app.openapi()["paths"]
    checked = []
    for path, ops in paths.items():
        if path == "/health":
            continue
        url = re.sub(r"\{topic\}", "a/b", re.sub(r"\{date\}", "2026-01-01", path))
        url = re.sub(r"\{[a-z_]+\}", "x1", url)
        for method in ops:
            r = client.request(method.upper(), url)
            assert r.status_code == 401, (method, path, r.status_code, r.text[:200])
            checked.append((method, path))
    assert len(checked) >= 25 and ("get", "/viewer/assets/{name}") in checked
