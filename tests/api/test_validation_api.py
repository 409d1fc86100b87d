"""Validate a stored run over REST: verdicts with spec IDs and evidence, cached per
spec, history kept, and the verdict sidecar MCAP written for dashboards."""

from __future__ import annotations

import numpy as np
import pandas as pd
from mcap.reader import make_reader

from mrlab.schemas import registry


def staircase_csv(dead_zone_mm: float = 2.5) -> bytes:
    """1 mm steps up 10 mm then down, 1 s holds at 200 Hz; the slave lags by a dead zone."""
    fs = 200
    levels = list(range(0, 11)) + list(range(9, -1, -1))
    master = np.repeat(np.array(levels, dtype=float), fs)
    t = np.arange(master.size) / fs
    slave = np.zeros_like(master)
    pos = 0.0
    for i, m in enumerate(master):  # backlash: the slave follows once the gap exceeds the dead zone
        if m - pos > dead_zone_mm / 2:
            pos = m - dead_zone_mm / 2
        elif pos - m > dead_zone_mm / 2:
            pos = m + dead_zone_mm / 2
        slave[i] = pos
    return pd.DataFrame({"t_s": t, "master_q1_mm": master, "slave_q1_mm": slave,
                         "line1_psi": 1.0 + 0 * t}).to_csv(index=False).encode()


def test_validate_then_read_verdicts(client, tokens, services):
    r = client.post("/api/v1/runs", headers=tokens["rig"], data={"rig": "bench-a", "kind": "staircase"},
                    files={"file": ("stair.csv", staircase_csv(), "text/csv")})
    assert r.status_code == 201, r.text
    run_id = r.json()["run"]["id"]
    v = client.post(f"/api/v1/runs/{run_id}/validate", headers=tokens["rig"])
    assert v.status_code == 200, v.text
    body = v.json()
    assert body["kind"] == "staircase" and body["kind_detected"] is False and body["cached"] is False
    checks = {x["check_id"]: x for x in body["verdicts"]}
    assert checks["motion_transmission.dead_zone"]["spec_ids"] == ["A2"]
    assert abs(checks["motion_transmission.dead_zone"]["value"] - 2.5e-3) < 0.2e-3  # known answer
    for x in body["verdicts"]:
        assert x["status"] in ("pass", "fail", "inconclusive", "not_applicable")
        assert x["spec_ids"] or x["check_id"].startswith("integrity.")  # data quality cites no figure
        if x["status"] != "pass":
            assert x["reason"]
    again = client.post(f"/api/v1/runs/{run_id}/validate", headers=tokens["rig"]).json()
    assert again["cached"] is True and again["id"] == body["id"]
    forced = client.post(f"/api/v1/runs/{run_id}/validate", headers=tokens["rig"], params={"force": True}).json()
    assert forced["id"] != body["id"]
    hist = client.get(f"/api/v1/runs/{run_id}/verdicts", headers=tokens["reader"]).json()
    assert [h["id"] for h in hist["history"]] == [forced["id"], body["id"]]
    assert hist["verdict"] == body["status"]
    listed = client.get("/api/v1/runs", headers=tokens["reader"], params={"verdict": body["status"]}).json()
    assert listed["total"] == 1

    side = services.settings.data_dir / "runs" / f"{run_id}.verdicts.mcap"
    with open(side, "rb") as fh:
        msgs = list(make_reader(fh).iter_messages(topics=["/validation/verdicts"]))
    cls = registry().message_class("mrlab.Verdict")
    assert {cls.FromString(m[2].data).check_id for m in msgs} == set(checks)


def test_unknown_spec_version_is_a_clear_error(client, tokens):
    r = client.post("/api/v1/runs", headers=tokens["rig"], data={"rig": "bench-a"},
                    files={"file": ("s.csv", staircase_csv(), "text/csv")})
    run_id = r.json()["run"]["id"]
    bad = client.post(f"/api/v1/runs/{run_id}/validate", headers=tokens["rig"], params={"spec": "v99"})
    assert bad.status_code == 422 and "v99" in bad.json()["detail"]
    assert client.post("/api/v1/runs/run_nope/validate", headers=tokens["rig"]).status_code == 404
    assert client.post(f"/api/v1/runs/{run_id}/validate", headers=tokens["reader"]).status_code == 403
