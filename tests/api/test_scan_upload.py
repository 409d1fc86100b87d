"""DICOM uploads become scan runs (images as foxglove.RawImage, SNR summary); robot
configurations are compared with their baseline; bad scans are refused, nothing stored."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np
import pydicom
import pytest
from mcap.reader import make_reader
from pydicom.data import get_testdata_file

from mrlab.schemas import registry

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "mr_snr"


def zip_of(files: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name, data in files.items():
            z.writestr(name, data)
    return buf.getvalue()


def ge_pair(snr_factor: float = 1.0, seed: int = 0) -> dict[str, bytes]:
    """The GE phantom pair; with snr_factor < 1, independent Gaussian noise is added to
    each image so that the subtraction SNR drops by that factor (a robot that costs SNR)."""
    paths = sorted((SHARED / "GE").glob("*.dcm"))
    dss = [pydicom.dcmread(p) for p in paths]
    px = [d.pixel_array.astype(np.float64) for d in dss]
    c = np.s_[108:148, 108:148]  # phantom centre
    noise0 = np.std(px[0][c] - px[1][c]) / np.sqrt(2)
    extra = noise0 * np.sqrt(1 / snr_factor**2 - 1)
    rng = np.random.default_rng(seed)
    out = {}
    for p, ds, a in zip(paths, dss, px):
        if snr_factor != 1.0:
            a = a + rng.normal(0, extra, a.shape)
            ds.PixelData = np.clip(np.round(a), 0, 65535).astype(ds.pixel_array.dtype).tobytes()
        buf = io.BytesIO()
        ds.save_as(buf)
        out[p.name] = buf.getvalue()
    return out


def post(client, headers, data, name, **fields):
    fields.setdefault("rig", "scanner-1")
    return client.post("/api/v1/runs", headers=headers, data=fields,
                       files={"file": (name, data, "application/octet-stream")})


@pytest.fixture
def need_shared():
    if not SHARED.is_dir():
        pytest.skip("../shared/data/mr_snr is not present")


def test_baseline_and_robot_scans(client, tokens, services, need_shared):
    base = post(client, tokens["rig"], zip_of(ge_pair()), "baseline.zip", configuration="baseline")
    assert base.status_code == 201, base.text
    run = base.json()["run"]
    assert run["kind"] == "mr_scan" and run["source"] == "scan"
    topics = {c["topic"]: c["message_count"] for c in run["channels"]}
    assert topics == {"/scanner/image": 2, "/scanner/summary": 1}

    robot = post(client, tokens["rig"], zip_of(ge_pair(snr_factor=0.9)), "in_bore.zip", configuration="in_bore",
                 baseline_run=run["id"])
    assert robot.status_code == 201, robot.text
    path = services.settings.data_dir / "runs" / f"{robot.json()['run']['id']}.mcap"
    reg = registry()
    with open(path, "rb") as fh:
        r = make_reader(fh)
        msgs = {ch.topic: reg.message_class(sch.name).FromString(m.data) for sch, ch, m in r.iter_messages()}
    img, summary = msgs["/scanner/image"], msgs["/scanner/summary"]
    assert (img.width, img.height, img.encoding) == (256, 256, "mono16")
    assert summary.configuration == "in_bore"
    assert summary.snr_change_pct == pytest.approx(-10.0, abs=2.0)  # noise added for SNR x 0.9; ROI sampling error ~1 %


def test_robot_scan_needs_a_baseline_with_the_same_protocol(client, tokens, need_shared):
    base = post(client, tokens["rig"], zip_of(ge_pair()), "baseline.zip", configuration="baseline").json()["run"]
    siemens = {p.name: p.read_bytes() for p in sorted((SHARED / "Siemens").glob("*.IMA"))}
    r = post(client, tokens["rig"], zip_of(siemens), "siemens.zip", configuration="bedside", baseline_run=base["id"])
    assert r.status_code == 422 and "protocol" in r.json()["detail"]
    r = post(client, tokens["rig"], zip_of(siemens), "siemens.zip", configuration="bedside")
    assert r.status_code == 422 and r.json()["field"] == "baseline_run"
    assert client.get("/api/v1/runs", headers=tokens["reader"]).json()["total"] == 1


def test_truncated_and_non_mr_dicom_are_refused(client, tokens):
    trunc = Path(get_testdata_file("MR_truncated.dcm")).read_bytes()
    r = post(client, tokens["rig"], trunc, "MR_truncated.dcm", configuration="baseline")
    assert r.status_code == 422 and r.json()["file"]
    ct = Path(get_testdata_file("CT_small.dcm")).read_bytes()
    r = post(client, tokens["rig"], ct, "CT_small.dcm", configuration="baseline")
    assert r.status_code == 422 and "MR" in r.json()["detail"]
    assert client.get("/api/v1/runs", headers=tokens["reader"]).json()["total"] == 0


def test_scan_runs_are_validated_against_m1_m2_m3(client, tokens, need_shared):
    base = post(client, tokens["rig"], zip_of(ge_pair()), "baseline.zip", configuration="baseline").json()["run"]
    vb = client.post(f"/api/v1/runs/{base['id']}/validate", headers=tokens["rig"]).json()
    ids = {v["check_id"]: v for v in vb["verdicts"]}
    assert vb["kind"] == "mr_scan"
    assert all(k.startswith("scan.protocol.") for k in ids)  # the baseline is only checked against M1
    tr = ids["scan.protocol.tr_s.baseline"]
    assert tr["status"] == "not_applicable" and tr["spec_ids"] == ["M1"]  # hazen's phantom: TR 1000 ms, M1 says 500
    assert "another protocol than M1" in tr["reason"] and tr["value"] == pytest.approx(1.0)
    assert vb["status"] != "fail"  # a baseline taken with another protocol is no failure

    noisy = post(client, tokens["rig"], zip_of(ge_pair(snr_factor=0.9)), "in_bore.zip", configuration="in_bore",
                 baseline_run=base["id"]).json()["run"]
    v = client.post(f"/api/v1/runs/{noisy['id']}/validate", headers=tokens["rig"]).json()
    ids = {x["check_id"]: x for x in v["verdicts"]}
    snr = ids["scan.snr_change.in_bore"]
    # TR/TE are not the paper's: the comparison with the paper's limit does not apply; the value stays
    assert snr["spec_ids"] == ["M2"] and snr["status"] == "not_applicable"
    assert snr["details"]["against_paper_limit"] == "fail"  # -10 % against a 0.59 % limit
    assert snr["value"] == pytest.approx(-10.0, abs=2.0) and snr["threshold"] == pytest.approx(0.59)
    assert "protocol differs from M1 in tr_s, te_s" in snr["reason"]
    dist = ids["scan.distortion_sagittal.in_bore"]
    assert dist["spec_ids"] == ["M3"] and dist["status"] == "not_applicable"
    assert dist["details"]["against_paper_limit"] == "pass"  # added noise moves no edges
    assert v["baseline_run"] == base["id"]
