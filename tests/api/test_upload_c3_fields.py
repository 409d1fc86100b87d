"""Every metadata key the checks read is accepted at the edges: `angle_feedback_on_s`
(C3/C4) through the upload form, into the run's metadata, and used by the check."""

from __future__ import annotations

import numpy as np


def _csv() -> bytes:
    t = np.arange(0, 80, 0.01)
    ref = 5 * np.sin(2 * np.pi * 0.05 * t)
    err = np.where(t < 40, 2.0, 1.0) * np.sin(2 * np.pi * 0.37 * t) * np.sqrt(2)
    rows = "".join(f"{a:.2f},{r + e:.6f},{r:.6f},{20 + e / 2:.6f},20\n" for a, r, e in zip(t, ref, err))
    return ("t_s,imu_theta_deg,imu_theta_ref_deg,imu_phi_deg,imu_phi_ref_deg\n" + rows).encode()


def test_angle_feedback_on_s_is_accepted_and_used(client, tokens):
    r = client.post("/api/v1/runs", headers=tokens["rig"],
                    data={"rig": "bench-a", "kind": "angle_compensation", "angle_feedback_on_s": "40"},
                    files={"file": ("comp.csv", _csv(), "text/csv")})
    assert r.status_code == 201, r.text
    run = r.json()["run"]
    assert float(run["metadata"]["angle_feedback_on_s"]) == 40.0
    v = client.post(f"/api/v1/runs/{run['id']}/validate", headers=tokens["rig"]).json()
    checks = {x["check_id"]: x for x in v["verdicts"]}
    rms = checks["angle_compensation.theta_rms_closed"]
    assert rms["details"]["switch_source"] == "metadata angle_feedback_on_s"
    assert rms["details"]["reference"].startswith("logged")
    assert abs(rms["value"] - np.radians(1.0)) < 0.05 * np.radians(1.0)


def test_a_bad_feedback_time_is_a_problem_naming_the_field(client, tokens):
    r = client.post("/api/v1/runs", headers=tokens["rig"],
                    data={"rig": "bench-a", "angle_feedback_on_s": "-3"},
                    files={"file": ("comp.csv", _csv(), "text/csv")})
    assert r.status_code == 422 and r.json()["field"] == "angle_feedback_on_s"
