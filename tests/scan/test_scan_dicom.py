"""The DICOM edge: files, folders, zips and bytes recognised by content; clear BadUploads."""

from __future__ import annotations

import io
import shutil
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pydicom
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydicom.data import get_testdata_file

from mrlab.errors import BadUpload
from mrlab.scan.dicom import is_dicom_bytes, load_dicom
from mrlab.scan.series import analyse_scan, ensure_same_acquisition, group_series, subtraction_pair

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "mr_snr"
needs_shared = pytest.mark.skipif(not DATA.is_dir(), reason="../shared/data/mr_snr absent")


def local(name: str) -> str:
    """A pydicom test file shipped in the wheel (never one that would be downloaded)."""
    path = get_testdata_file(name, download=False)
    if path is None:
        pytest.skip(f"pydicom test file {name} not installed")
    return path


def test_mr_small_protocol_in_si():
    [im] = load_dicom(local("MR_small.dcm"))
    ds = pydicom.dcmread(local("MR_small.dcm"))
    p = im.acquisition
    assert im.pixels.shape == (64, 64)
    assert np.array_equal(im.pixels, ds.pixel_array)
    assert p.modality == "MR" and p.rows == 64 and p.cols == 64
    assert p.tr_s == pytest.approx(float(ds.RepetitionTime) / 1000)
    assert p.te_s == pytest.approx(float(ds.EchoTime) / 1000)
    assert p.flip_rad == pytest.approx(np.deg2rad(float(ds.FlipAngle)))
    assert p.pixel_spacing_m == pytest.approx(tuple(float(x) / 1000 for x in ds.PixelSpacing))
    assert p.slice_thickness_m == pytest.approx(float(ds.SliceThickness) / 1000)
    assert im.series_uid == ds.SeriesInstanceUID


@pytest.mark.filterwarnings("ignore:The pixel data is .* excess padding")
@pytest.mark.parametrize("variant", ["MR_small_bigendian.dcm", "MR_small_RLE.dcm", "MR_small_implicit.dcm",
                                     "MR_small_padded.dcm"])
def test_encodings_decode_to_the_same_pixels(variant):
    [ref] = load_dicom(local("MR_small.dcm"))
    [im] = load_dicom(local(variant))
    assert im.pixels.dtype.isnative
    assert np.array_equal(im.pixels, ref.pixels)


def test_truncated_pixel_data_is_a_clear_error():
    with pytest.raises(BadUpload) as ei:
        load_dicom(local("MR_truncated.dcm"))
    assert "truncated pixel data" in ei.value.reason
    assert ei.value.context["file"].endswith("MR_truncated.dcm")
    assert ei.value.context["field"] == "PixelData"


def test_file_cut_before_its_pixel_data_says_so():
    data = Path(local("MR_small.dcm")).read_bytes()
    cut = data[: data.rindex(b"\xe0\x7f\x10\x00")]  # just before the (7FE0,0010) PixelData element
    with pytest.raises(BadUpload) as ei:
        load_dicom(cut, name="cut.dcm")
    assert ei.value.reason.startswith("truncated before its pixel data: the header describes a 64 x 64 image")
    assert ei.value.context["file"] == "cut.dcm" and ei.value.context["field"] == "PixelData"


def test_non_mr_modality_is_refused():
    with pytest.raises(BadUpload, match="modality is 'CT'") as ei:
        load_dicom(local("CT_small.dcm"))
    assert ei.value.context["field"] == "Modality"
    assert load_dicom(local("CT_small.dcm"), require_modality=None)[0].acquisition.modality == "CT"


def test_non_dicom_content_is_refused(tmp_path):
    f = tmp_path / "scan.dcm"  # a DICOM extension does not make it DICOM
    f.write_bytes(b"this is a text file, not an image\n" * 10)
    with pytest.raises(BadUpload, match="not a DICOM file") as ei:
        load_dicom(f)
    assert ei.value.context["file"] == str(f)
    with pytest.raises(BadUpload, match="no DICOM image"):
        load_dicom(b"", name="empty.bin")


def test_preamble_less_file_is_read_by_content(tmp_path):
    ds = pydicom.dcmread(local("MR_small.dcm"))
    buf = io.BytesIO()
    ds.preamble = None
    pydicom.dcmwrite(buf, ds, enforce_file_format=False)
    raw = buf.getvalue()
    assert not is_dicom_bytes(raw)
    (tmp_path / "IMAGE0001").write_bytes(raw)  # no extension, no preamble
    [im] = load_dicom(tmp_path / "IMAGE0001")
    assert im.pixels.shape == (64, 64)


def test_non_strict_folder_skips_non_dicom(tmp_path):
    shutil.copy(local("MR_small.dcm"), tmp_path / "a.IMA")
    (tmp_path / "notes.txt").write_text("phantom scan, robot in bore")
    with pytest.raises(BadUpload, match="not a DICOM"):
        load_dicom(tmp_path)
    assert len(load_dicom(tmp_path, strict=False)) == 1


def test_zip_bytes_and_file_object(tmp_path):
    z = tmp_path / "upload.zip"
    with zipfile.ZipFile(z, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.write(local("MR_small.dcm"), "study/series/IM1")
        zf.writestr("__MACOSX/._IM1", b"junk")
        zf.writestr("study/", b"")
    for src in (z, z.read_bytes(), open(z, "rb")):
        [im] = load_dicom(src, name="upload.zip")
        assert im.source == "upload.zip:study/series/IM1"


def test_zip_member_errors_name_the_member(tmp_path):
    z = tmp_path / "upload.zip"
    with zipfile.ZipFile(z, "w") as zf:
        zf.write(local("MR_small.dcm"), "ok.dcm")
        zf.write(local("MR_truncated.dcm"), "bad.dcm")
    with pytest.raises(BadUpload) as ei:
        load_dicom(z)
    assert ei.value.context["file"].endswith("upload.zip:bad.dcm")


def test_stored_pixels_kept_and_rescale_carried_beside_them(tmp_path):
    """hazen measures stored values; the rescaled (physical) ones are derived on demand."""
    ds = pydicom.dcmread(local("MR_small.dcm"))
    ds.RescaleSlope, ds.RescaleIntercept = 2.0, -5.0
    ds.save_as(tmp_path / "r.dcm")
    [im] = load_dicom(tmp_path / "r.dcm")
    assert np.array_equal(im.pixels, ds.pixel_array) and im.pixels.dtype == ds.pixel_array.dtype
    assert (im.rescale_slope, im.rescale_intercept) == (2.0, -5.0) and im.has_rescale
    assert np.allclose(im.rescaled_pixels, ds.pixel_array * 2.0 - 5.0)
    [plain] = load_dicom(local("MR_small.dcm"))
    assert not plain.has_rescale and plain.rescaled_pixels is plain.pixels


@needs_shared
def test_siemens_ima_recognised_and_zipped_folder(tmp_path):
    z = tmp_path / "siemens.zip"
    with zipfile.ZipFile(z, "w", zipfile.ZIP_DEFLATED) as zf:
        for f in sorted((DATA / "Siemens").iterdir()):
            zf.write(f, f"Siemens/{f.name}")
    series = group_series(load_dicom(z, name="siemens.zip"))
    assert [s.sources[0] for s in series] == ["siemens.zip:Siemens/tra_250_2meas_1.IMA",
                                              "siemens.zip:Siemens/tra_250_2meas_2.IMA"]
    assert series[0].acquisition.orientation == "transverse"
    assert series[0].acquisition.tr_s == pytest.approx(1.0)


@needs_shared
def test_single_image_where_a_pair_is_needed():
    series = group_series(load_dicom(DATA / "GE" / "IM-0003-0001.dcm"))
    with pytest.raises(BadUpload, match="pair of repeated acquisitions") as ei:
        subtraction_pair(series)
    assert ei.value.context["file"].endswith("IM-0003-0001.dcm")
    # the analysis still gives the single-image methods and says why subtraction is missing
    a = analyse_scan(series, "baseline")
    assert "subtraction" not in a.snr and "smoothed_subtraction" in a.snr
    assert any("pair" in n for n in a.notes)
    with pytest.raises(BadUpload, match="pair of repeated acquisitions"):
        analyse_scan(series, "baseline", require_pair=True)


@needs_shared
def test_protocols_differing_between_baseline_and_robot(tmp_path):
    ds = pydicom.dcmread(DATA / "GE" / "IM-0003-0001.dcm")
    ds.RepetitionTime = 500
    ds.SeriesInstanceUID = ds.SeriesInstanceUID + ".9"
    ds.save_as(tmp_path / "robot.dcm")
    [base] = group_series(load_dicom(DATA / "GE" / "IM-0003-0001.dcm"))
    [robot] = group_series(load_dicom(tmp_path / "robot.dcm"))
    with pytest.raises(BadUpload, match="tr_s: 1.0 vs 0.5") as ei:
        ensure_same_acquisition(base, robot, "baseline and in_bore")
    assert ei.value.context["file"].endswith("robot.dcm")
    # and a "pair" whose halves differ in protocol is refused too
    with pytest.raises(BadUpload, match="protocols differ"):
        subtraction_pair([base, robot])


def test_series_with_mixed_protocols_refused():
    [im] = load_dicom(local("MR_small.dcm"))
    other = replace(im, acquisition=replace(im.acquisition, te_s=im.acquisition.te_s * 2), source="other.dcm")
    with pytest.raises(BadUpload, match="te_s") as ei:
        group_series([im, other])
    assert ei.value.context["file"] == "other.dcm"



@pytest.mark.filterwarnings("ignore::UserWarning")  # pydicom warns about the corrupted values: expected
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(min_size=0, max_size=600), st.sampled_from(["head", "junk", "cut", "flip"]))
def test_arbitrary_bytes_give_images_or_bad_upload(data, mode):
    """Parser robustness: random, DICM-prefixed random, truncated and byte-corrupted DICOM
    either decode or raise BadUpload, never another exception."""
    real = Path(local("MR_small.dcm")).read_bytes()
    if mode == "head":
        data = b"\0" * 128 + b"DICM" + data
    elif mode == "cut":
        data = real[: max(132, len(data) * 16 % len(real))]
    elif mode == "flip":  # overwrite header bytes (tags, VRs, lengths) with the drawn bytes
        buf = bytearray(real)
        for i, byte in enumerate(data[:60]):
            buf[132 + (i * 97 + byte) % 1100] = byte
        data = bytes(buf)
    try:
        images = load_dicom(data, name="fuzz.bin")
    except BadUpload as exc:
        assert exc.context["file"].startswith("fuzz.bin")
    else:
        assert all(im.pixels.ndim == 2 for im in images)


@needs_shared
def test_acquisition_time_from_header():
    ims = load_dicom(DATA / "GE")
    # GE AcquisitionDate/Time 20180820 112124, no timezone in the header: taken as UTC
    assert ims[0].acquired_ns == 1534764084 * 10**9
    assert ims[1].acquired_ns - ims[0].acquired_ns == 300 * 10**9  # the repeat ran 5 min later


def test_acquisition_time_with_timezone(tmp_path):
    ds = pydicom.dcmread(local("MR_small.dcm"))
    ds.AcquisitionDateTime = "20200102030405.5"
    ds.TimezoneOffsetFromUTC = "+0100"
    ds.save_as(tmp_path / "t.dcm")
    [im] = load_dicom(tmp_path / "t.dcm")
    assert im.acquired_ns == (1577934245 - 3600) * 10**9 + 500_000_000


def test_multiframe_is_split_into_frames(tmp_path):
    ds = pydicom.dcmread(local("MR_small.dcm"))
    frames = np.stack([ds.pixel_array + k for k in range(4)]).astype(ds.pixel_array.dtype)
    ds.NumberOfFrames = 4
    ds.PixelData = frames.tobytes()
    ds.save_as(tmp_path / "mf.dcm")
    ims = load_dicom(tmp_path / "mf.dcm")
    assert [im.source.rsplit("#", 1)[1] for im in ims] == ["frame1", "frame2", "frame3", "frame4"]
    assert all(np.array_equal(im.pixels, frames[k]) for k, im in enumerate(ims))
    [series] = group_series(ims)
    assert [im.source[-1] for im in series.images] == ["1", "2", "3", "4"]
    a, b = subtraction_pair([series])  # same slice four times: repeats interleave
    assert len(a.images) == len(b.images) == 2


def test_more_than_two_series_is_refused_with_a_listing():
    [im] = load_dicom(local("MR_small.dcm"))
    s = [replace(im, series_uid=f"u{k}", series_number=k, source=f"f{k}.dcm") for k in range(3)]
    with pytest.raises(BadUpload, match=r"got 3: #0 .*#2"):
        subtraction_pair(group_series(s))


def test_small_image_gets_a_clear_roi_error_and_given_rois_work():
    from mrlab.scan.phantom import Roi
    series = group_series(load_dicom(local("MR_small.dcm")))  # 64x64: the +-50 px layout cannot fit
    with pytest.raises(BadUpload, match="five-ROI layout .* does not fit"):
        analyse_scan(series, "baseline")
    a = analyse_scan(series, "baseline", rois=[Roi(27, 27, 10, 10)])
    assert "smoothed_subtraction" in a.snr
    assert any("normalised SNR not computed" in n and "bandwidth" in n for n in a.notes)  # no PixelBandwidth


def test_dicom_holding_a_zip_signature_is_still_dicom(tmp_path):
    """Content decides: a DICOM whose pixels end in a zip end-of-directory record is DICOM."""
    ds = pydicom.dcmread(local("MR_small.dcm"))
    px = bytearray(ds.PixelData)
    px[-22:] = b"PK\x05\x06" + b"\0" * 18  # a valid empty-zip end record
    ds.PixelData = bytes(px)
    ds.save_as(tmp_path / "x.dcm")
    assert zipfile.is_zipfile(tmp_path / "x.dcm")
    [im] = load_dicom(tmp_path / "x.dcm")
    assert im.pixels.shape == (64, 64)


def test_corrupt_zip_member_is_a_clear_error(tmp_path):
    z = tmp_path / "u.zip"
    with zipfile.ZipFile(z, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.write(local("MR_small.dcm"), "a.dcm")
        zf.write(local("MR_small.dcm"), "b.dcm")
    raw = z.read_bytes()
    bad = raw[:40] + b"\xff" * 200 + raw[240:]  # corrupt the first member's compressed data
    with pytest.raises(BadUpload, match="zip|DICOM") as ei:
        load_dicom(bad, name="u.zip")
    assert ei.value.context["file"].startswith("u.zip")
