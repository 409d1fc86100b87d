"""DICOM uploads as a radiographer makes them: a series as several `file` parts (same run
as its zip), duplicates warned about by name, non-DICOM parts refused naming the file;
the reply and GET /runs/{id} carry the scan's results."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import pytest

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "mr_snr"


@pytest.fixture
def siemens():
    if not (SHARED / "Siemens").is_dir():
        pytest.skip("../shared/data/mr_snr/Siemens is not present (hazen's phantom pair)")
    return {p.name: p.read_bytes() for p in sorted((SHARED / "Siemens").glob("*.IMA"))}


def parts(files: list[tuple[str, bytes]]):
    return [("file", (name, data, "application/octet-stream")) for name, data in files]


def upload(client, headers, files, **fields):
    fields = {"rig": "scanner-1", "configuration": "baseline", **fields}
    return client.post("/api/v1/runs", headers=headers, data=fields, files=parts(files))


def test_two_parts_are_one_pair_like_the_zip(client, tokens, siemens):
    r = upload(client, tokens["rig"], list(siemens.items()))
    assert r.status_code == 201, r.text
    body = r.json()
    scan = body["run"]["scan"]
    bundle = f"{next(iter(siemens))} and 1 more.zip"
    assert [im["source"] for im in scan["images"]] == [f"{bundle}:{n}" for n in siemens]
    assert body["warnings"] == [] and scan["warnings"] == []
    [pair] = scan["pairs"]
    sub = pair["subtraction"]
    assert len(sub["rois"]) == 5 and all(x["signal_mean"] > 0 and x["noise_sd"] > 0 for x in sub["rois"])
    assert sub["snr_normalised"] == pytest.approx(sub["snr"] * sub["normalisation_factor"])
    assert scan["summary"]["snr"] == pytest.approx(sub["snr"]) and scan["checks_snr_method"] == "subtraction"
    assert all(im["smoothed"]["snr"] > 0 for im in scan["images"])  # each image's own smoothed SNR
    assert scan["scanner"] == "SIEMENS Aera 1.5 T"

    # the same files in the other order: the same bundle, the same run
    again = upload(client, tokens["rig"], list(reversed(list(siemens.items()))))
    assert again.status_code == 200 and again.json()["run"]["id"] == body["run"]["id"]
    shown = client.get(f"/api/v1/runs/{body['run']['id']}", headers=tokens["reader"]).json()
    assert shown["scan"] == scan and "scan_summary" not in shown["metadata"]

    # the pair as a zip gives the same SNR by every method
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name, data in siemens.items():
            z.writestr(name, data)
    z = upload(client, tokens["rig"], [("pair.zip", buf.getvalue())]).json()["run"]["scan"]
    assert z["pairs"][0]["subtraction"]["snr"] == sub["snr"]
    assert [im["smoothed"]["snr"] for im in z["images"]] == [im["smoothed"]["snr"] for im in scan["images"]]


def test_the_same_image_twice_is_named_not_silently_analysed(client, tokens, siemens):
    name, data = next(iter(siemens.items()))
    r = upload(client, tokens["rig"], [(name, data), ("copy.IMA", data)])
    assert r.status_code == 201, r.text
    body = r.json()
    warn = [w for w in body["warnings"] if "duplicates" in w]
    assert len(warn) == 1 and "copy.IMA" in warn[0] and name in warn[0] and "SOPInstanceUID" in warn[0]
    scan = body["run"]["scan"]
    assert scan["warnings"] == warn
    assert scan["pairs"] == [] and len(scan["images"]) == 1  # one image: no pair, and the notes say why
    assert any("subtraction SNR not computed" in n for n in scan["notes"])


def test_a_non_dicom_part_is_refused_naming_it(client, tokens, services, siemens):
    name, data = next(iter(siemens.items()))
    r = upload(client, tokens["rig"], [(name, data), ("notes.csv", b"t_s,q1_m\n0,0\n")])
    assert r.status_code == 422, r.text
    p = r.json()
    assert p["file"] == "notes.csv" and "not DICOM" in p["detail"]
    r = upload(client, tokens["rig"], [(name, data), ("empty.IMA", b"")])
    assert r.status_code == 422 and r.json()["file"] == "empty.IMA"
    assert client.get("/api/v1/runs", headers=tokens["reader"]).json()["total"] == 0
    assert not [p.name for p in services.store.tmp_dir.iterdir() if p.name.endswith(".part")]  # parts removed
