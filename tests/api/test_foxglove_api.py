"""Foxglove from the service: the layout per kind, the MCAP with verdicts and robot added,
a ticket URL the web app opens without a header (only for that run and those options),
CORS for a configured origin only; every downloaded file read by both readers."""

from __future__ import annotations

from urllib.parse import parse_qs, urlsplit

import numpy as np
from fastapi.testclient import TestClient

from mrlab.api.app import create_app
from tests.mcap_readers import both_readers


def _uploaded(client, services, tokens, tmp_path) -> str:
    """A 2 s staircase log (slave and master q1, q2, z; lines), validated."""
    t = np.arange(2000) / 1000.0
    step = np.floor(t / 0.25)
    rows = ["t_s,master_q1_mm,slave_q1_mm,master_q2_mm,slave_q2_mm,slave_z_mm,line1_psi"]
    rows += [f"{a:.3f},{m:.3f},{0.95 * m:.4f},{-m:.3f},{-0.95 * m:.4f},{a:.3f},{2 + m / 10:.4f}" for a, m in zip(t, step)]
    csv = tmp_path / "stairs.csv"
    csv.write_text("\n".join(rows) + "\n")
    with open(csv, "rb") as fh:
        r = client.post("/api/v1/runs", headers=tokens["rig"], files={"file": ("stairs.csv", fh, "text/csv")},
                        data={"rig": "rig-a", "kind": "staircase", "tubing_length_ft": "30"})
    assert r.status_code == 201, r.text
    rid = r.json()["run"]["id"]
    services.validator.validate(rid)
    return rid


def test_mcap_with_verdicts_and_robot_by_ticket(client, services, tokens, tmp_path) -> None:
    auto_client = client
    rid = _uploaded(client, services, tokens, tmp_path)
    links = auto_client.get(f"/api/v1/runs/{rid}/foxglove", headers=tokens["reader"]).json()
    url = urlsplit(links["mcap_url"])
    assert parse_qs(urlsplit(links["foxglove_url"]).query)["ds.url"] == [links["mcap_url"]]
    r = auto_client.get(f"{url.path}?{url.query}")  # no header: the ticket authorises
    assert r.status_code == 200, r.text
    path = tmp_path / "view.mcap"
    path.write_bytes(r.content)
    ch = both_readers(path)["channels"]
    assert {"/tf", "/robot/scene", "/validation/verdicts", "/slave/actuators"} <= set(ch)
    assert ch["/validation/verdicts"]["count"] > 0 and ch["/tf"]["count"] >= 45  # 2 s at 25 Hz
    part = auto_client.get(f"{url.path}?{url.query}", headers={"Range": "bytes=0-7"})
    assert part.status_code == 206 and part.content == b"\x89MCAP0\r\n"
    # the ticket opens that run with those options only, and never without one
    q = parse_qs(url.query)
    assert auto_client.get(f"{url.path}?verdicts=false&robot=true&ticket={q['ticket'][0]}").status_code == 401
    assert auto_client.get(url.path).status_code == 401
    plain = auto_client.get(url.path, headers=tokens["reader"])
    raw = tmp_path / "plain.mcap"
    raw.write_bytes(plain.content)
    assert "/tf" not in both_readers(raw)["channels"]  # the stored run file as it is


def test_layout_json_follows_the_kind(client, services, tokens, tmp_path) -> None:
    auto_client = client
    rid = _uploaded(client, services, tokens, tmp_path)
    r = auto_client.get(f"/api/v1/runs/{rid}/layout.json", headers=tokens["reader"])
    assert r.status_code == 200
    paths = [p["value"] for k, v in r.json()["configById"].items() if k.startswith("Plot!") for p in v["paths"]]
    assert "/needle/imu.theta_rad" in paths  # staircase: an angulation layout
    assert auto_client.get(f"/api/v1/runs/{rid}/layout.json?kind=insertion_force", headers=tokens["reader"]).status_code == 200
    bad = auto_client.get(f"/api/v1/runs/{rid}/layout.json?kind=juggle", headers=tokens["reader"])
    assert bad.status_code == 422 and bad.json()["field"] == "kind"
    assert auto_client.get(f"/api/v1/runs/{rid}/layout.json").status_code == 401


def test_cors_only_for_the_configured_origin(settings, services, tokens) -> None:
    settings.cors_origins = "https://app.foxglove.dev"
    with TestClient(create_app(settings, services)) as c:
        ok = c.options("/api/v1/runs", headers={"Origin": "https://app.foxglove.dev", "Access-Control-Request-Method": "GET",
                                               "Access-Control-Request-Headers": "range"})
        assert ok.headers.get("access-control-allow-origin") == "https://app.foxglove.dev"
        r = c.get("/health", headers={"Origin": "https://app.foxglove.dev"})
        assert "Content-Range" in r.headers.get("access-control-expose-headers", "")
        other = c.get("/health", headers={"Origin": "https://evil.example"})
        assert "access-control-allow-origin" not in other.headers
