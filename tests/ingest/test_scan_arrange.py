"""Arranging a radiographer's upload: duplicates dropped and named, one series holding
repeated acquisitions split into the pair (by AcquisitionNumber, else timing), several
files bundled into one deterministic zip."""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pytest

from mrlab.errors import BadUpload
from mrlab.ingest.arrange import arrange, drop_duplicates, split_acquisitions
from mrlab.ingest.bundle import bundle_folder, bundle_parts
from mrlab.scan import analyse_scan, subtraction_pair
from mrlab.scan.series import ScanImage, group_series
from tests.scan.scan_synth import SAGITTAL_IOP, ellipse_coverage, magnitude_image, synth_acquisition

COVER = ellipse_coverage(256, (128, 128), (90, 90))


def image(source: str, *, sop: str, z_m: float = 0.0, acq: int | None = None, t_ns: int | None = None,
          inst: int = 1, seed: int = 0, series: str = "1.2.3", pixels=None) -> ScanImage:
    px = pixels if pixels is not None else magnitude_image(COVER, 1000.0, 10.0, np.random.default_rng(seed))
    return ScanImage(pixels=px, acquisition=synth_acquisition(), source=source, series_uid=series, study_uid="s", sop_uid=sop,
                     series_number=1, instance_number=inst, description="SNR", orientation_cosines=SAGITTAL_IOP,
                     position_m=(z_m, 0.0, 0.0), acquired_ns=t_ns, acquisition_number=acq)


def test_same_sop_twice_is_dropped_and_named():
    a = image("a.dcm", sop="1.1")
    keep, warnings = drop_duplicates([a, image("copy of a.dcm", sop="1.1", seed=1), image("b.dcm", sop="1.2", seed=2)])
    assert [im.source for im in keep] == ["a.dcm", "b.dcm"]
    assert warnings == ["copy of a.dcm duplicates a.dcm (same SOPInstanceUID 1.1): analysed once"]


def test_frames_of_one_file_share_a_uid_and_are_kept():
    frames = [image(f"mf.dcm#frame{k}", sop="9.9", inst=k, z_m=k * 5e-3, seed=k) for k in range(3)]
    keep, warnings = drop_duplicates(frames)
    assert len(keep) == 3 and warnings == []


def test_identical_pixels_at_one_position_are_a_duplicate():
    px = magnitude_image(COVER, 1000.0, 10.0, np.random.default_rng(5))
    keep, warnings = drop_duplicates([image("x.dcm", sop="1", pixels=px), image("y.dcm", sop="2", pixels=px.copy())])
    assert len(keep) == 1 and "identical pixels" in warnings[0] and "y.dcm" in warnings[0]
    # the same pixels at another slice position are another slice, not a copy
    keep, warnings = drop_duplicates([image("x.dcm", sop="1", pixels=px), image("y.dcm", sop="2", z_m=5e-3, pixels=px)])
    assert len(keep) == 2 and warnings == []


@pytest.mark.parametrize("by", ["acquisition_number", "timing"])
def test_one_series_with_two_acquisitions_is_split_into_the_pair(by):
    ims = []
    for rep in (2, 1):  # the second acquisition listed first: order comes from the headers
        for k in range(3):
            ims.append(image(f"r{rep}s{k}.dcm", sop=f"{rep}.{k}", z_m=-k * 5e-3,  # location along the normal (-x): k ascending
                              inst=10 * rep + k, seed=10 * rep + k,
                             acq=rep if by == "acquisition_number" else None,
                             t_ns=None if by == "acquisition_number" else rep * 10**9 + k))
    [s] = group_series(ims)
    first, second = split_acquisitions(s)
    assert [im.source for im in first.images] == ["r1s0.dcm", "r1s1.dcm", "r1s2.dcm"]
    assert [im.source for im in second.images] == ["r2s0.dcm", "r2s1.dcm", "r2s2.dcm"]
    series, warnings, notes = arrange(ims)
    assert warnings == [] and "2 acquisitions of 3 slice(s)" in notes[0]
    a, b = subtraction_pair(series)
    assert a.images[0].source == "r1s0.dcm" and b.images[0].source == "r2s0.dcm"
    analysis = analyse_scan(series, "baseline")
    # signal 1000 over noise SD 10 per image: subtraction SNR ~100 (hazen's ROIs, 400 px each: +-10 %)
    assert analysis.snr["subtraction"].snr == pytest.approx(100.0, rel=0.1)


def test_uneven_repeats_are_left_as_one_series():
    ims = [image("a.dcm", sop="1", seed=1), image("b.dcm", sop="2", seed=2), image("c.dcm", sop="3", z_m=5e-3, seed=3)]
    [s] = group_series(ims)
    assert split_acquisitions(s) == [s]


def dicom_bytes(seed: int) -> bytes:
    return b"\0" * 128 + b"DICM" + bytes([seed]) * 64


def test_bundle_is_the_same_whatever_the_order(tmp_path):
    files = []
    for i, name in enumerate(["b.IMA", "a.IMA", "a.IMA"]):  # the same name twice: kept as a~2
        p = tmp_path / f"part{i}"
        p.write_bytes(dicom_bytes(i))
        files.append((name, p))
    one = bundle_parts(files, tmp_path / "one.zip")
    two = bundle_parts(list(reversed(files)), tmp_path / "two.zip")
    assert one.sha256 == two.sha256 and one.filename == "b.IMA and 2 more.zip"
    with zipfile.ZipFile(tmp_path / "one.zip") as z:
        assert z.namelist() == ["a.IMA", "a~2.IMA", "b.IMA"]
        assert z.read("b.IMA") == dicom_bytes(0)


def test_bundle_refuses_what_is_not_one_dicom_series(tmp_path):
    dcm, csv, zp = tmp_path / "x", tmp_path / "y", tmp_path / "z"
    dcm.write_bytes(dicom_bytes(1))
    csv.write_bytes(b"t_s,q1_m\n0,0\n")
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("m.dcm", dicom_bytes(2))
    zp.write_bytes(buf.getvalue())
    with pytest.raises(BadUpload) as e:
        bundle_parts([("x.dcm", dcm), ("run.csv", csv)], tmp_path / "o.zip")
    assert e.value.context["file"] == "run.csv" and "not DICOM" in e.value.reason
    with pytest.raises(BadUpload) as e:
        bundle_parts([("x.dcm", dcm), ("pair.zip", zp)], tmp_path / "o.zip")
    assert e.value.context["file"] == "pair.zip"
    assert not (tmp_path / "o.zip").exists()


def test_folder_bundle_skips_what_is_not_dicom(tmp_path):
    d = tmp_path / "export"
    (d / "series2").mkdir(parents=True)
    (d / "IM1").write_bytes(dicom_bytes(1))
    (d / "series2" / "IM1").write_bytes(dicom_bytes(2))
    (d / "README.txt").write_text("exported by the scanner")
    (d / ".DS_Store").write_bytes(b"junk")
    b = bundle_folder(d, tmp_path / "f.zip")
    assert b.members == ("IM1", "series2/IM1") and b.skipped == ("README.txt",) and b.filename == "export.zip"
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "a.txt").write_text("x")
    with pytest.raises(BadUpload, match="no DICOM file"):
        bundle_folder(empty, tmp_path / "g.zip")
