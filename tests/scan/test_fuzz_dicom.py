"""Fuzzing the DICOM scan parser with hypothesis: real phantom files mutated (truncated,
bytes flipped, header tags rewritten at the byte level, pixel data dropped or resized,
wrong transfer syntax, NaN/huge spacing, impossible dates) and random bytes. Whatever the
bytes, the scan ingest either makes a run or raises an mrlab error (4xx) naming the file;
never an IndexError, ZeroDivisionError, a numpy or pydicom internal, or a struct error
from the MCAP writer. The REST upload of such a file answers 4xx problem details, never 500.
"""

from __future__ import annotations

import io
import os
import struct
import warnings
import zipfile
from pathlib import Path

import pydicom
import pytest
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st
from hypothesis.control import currently_in_test_context
from mcap.reader import make_reader
from pydicom.data import get_testdata_file
from pydicom.filereader import data_element_generator

from mrlab.api.problem_types import status_of
from mrlab.errors import MrlabError
from mrlab.ingest.meta import RunMeta
from mrlab.ingest.scan import write_scan_run
from mrlab.scan import load_dicom

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning", "ignore::RuntimeWarning")

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "mr_snr"
SCALE = float(os.environ.get("MRLAB_FUZZ_SCALE", "1"))  # e.g. 20 for a long local run
FUZZ = settings(max_examples=int(60 * SCALE), deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def _seeds() -> dict[str, bytes]:
    """Real MR phantom files: hazen's GE and Siemens (shared data) and pydicom's MR_small."""
    out = {}
    for p in (SHARED / "GE" / "IM-0003-0001.dcm", SHARED / "Siemens" / "tra_250_2meas_1.IMA"):
        if p.is_file():
            out[p.name] = p.read_bytes()
    small = get_testdata_file("MR_small.dcm", download=False)
    if small:
        out["MR_small.dcm"] = Path(small).read_bytes()
    return out


SEEDS = _seeds()
if not SEEDS:
    pytest.skip("no MR DICOM seed file (../shared/data/mr_snr or pydicom's MR_small.dcm)", allow_module_level=True)
SEED_NAMES = sorted(SEEDS)

# -- raw element editing ------------------------------------------------------------

_LONG_VRS = {"OB", "OD", "OF", "OL", "OV", "OW", "SQ", "SV", "UC", "UN", "UR", "UT", "UV"}
_TEXT_VRS = {"AE", "AS", "CS", "DA", "DS", "DT", "IS", "LO", "LT", "PN", "SH", "ST", "TM", "UC", "UI", "UR", "UT"}


def elements(data: bytes) -> dict[int, tuple[str, int, int]]:
    """tag -> (VR, value offset, value length) of the top-level elements (explicit VR LE)."""
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for el in data_element_generator(io.BytesIO(data[132:]), False, True, defer_size=16):
            tell = getattr(el, "value_tell", None)
            if tell is not None and el.length != 0xFFFFFFFF:
                out[int(el.tag)] = (el.VR, 132 + tell, el.length)
    return out


def set_raw(data: bytes, keyword: str, value: bytes | None) -> bytes:
    """The file with one element's value bytes replaced (length field rewritten), or the
    element removed when value is None; the rest is left byte for byte. A file that is not
    explicit VR little endian any more is returned unchanged."""
    tag = int(pydicom.datadict.tag_for_keyword(keyword))
    try:
        index = elements(data)
    except Exception:  # the walk itself fails on a file broken elsewhere
        return data
    if tag not in index:
        return data
    vr, at, length = index[tag]
    head = 4 if vr in _LONG_VRS else 2  # size of the length field
    if value is None:  # tag (4), VR (2), reserved (2, long VRs only), length
        return data[:at - (12 if head == 4 else 8)] + data[at + length:]
    if len(value) % 2 and vr in _TEXT_VRS:
        value += b"\0" if vr == "UI" else b" "
    if head == 2:
        value = value[:0xFFFE]
    size = struct.pack("<I" if head == 4 else "<H", len(value))
    return data[:at - head] + size + value + data[at + length:]


def with_transfer_syntax(data: bytes, uid: str) -> bytes:
    """The file with a different Transfer Syntax UID and the meta group length fixed up."""
    out = set_raw(data, "TransferSyntaxUID", uid.encode("ascii", "replace"))
    if out is data:
        return data
    meta_end = max(at + n for tag, (_, at, n) in elements(out).items() if tag >> 16 == 0x0002)
    return out[:140] + struct.pack("<I", meta_end - 144) + out[144:]


# -- the check ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("dicomfuzz")


def assert_not_masked(exc: MrlabError) -> None:
    """The parser turns what pydicom raises on corrupt bytes into a BadUpload; an exception
    raised by mrlab's own code (an IndexError in its arithmetic...) is a bug even when that
    net catches it."""
    cause = exc.__cause__
    if cause is None or "cannot be parsed" not in exc.detail:  # the nets in mrlab.scan.dicom
        return
    tb = cause.__traceback__
    while tb.tb_next is not None:
        tb = tb.tb_next
    where = tb.tb_frame.f_code.co_filename
    assert "/mrlab/" not in where, (f"{type(cause).__name__} raised in {where}:{tb.tb_lineno} became "
                                     f"'{exc.detail}'")


def label(outcome: str) -> None:
    """Outcome counts for --hypothesis-show-statistics (how deep the mutations get)."""
    if currently_in_test_context():
        event(outcome)


def ingest(work: Path, data: bytes, name: str = "scan.dcm") -> dict | None:
    """write_scan_run on the bytes (as the upload path does for a baseline): the run's
    extra metadata, or None after an mrlab error that must be a 4xx naming the file."""
    src, out = work / "upload.bin", work / "run.mcap.part"
    src.write_bytes(data)
    out.unlink(missing_ok=True)
    try:
        extra = write_scan_run(src, name, RunMeta(rig="fuzz", configuration="baseline"), out,
                               catalog=None, store=None)
    except MrlabError as exc:
        assert status_of(exc) < 500, exc
        assert exc.detail
        assert str(exc.context.get("file", "")).startswith(name), f"error does not name the file: {exc}"
        assert_not_masked(exc)
        label(f"refused: {getattr(exc, 'reason', exc.detail).split(':')[0][:40]}")
        return None
    label("run written")
    with open(out, "rb") as fh:  # a run that was written must read back
        topics = {ch.topic for _, ch, _ in make_reader(fh).iter_messages()}
    assert topics == {"/scanner/image", "/scanner/summary"}
    assert extra["format"] == "dicom" and int(extra["clock_epoch_ns"]) >= 0
    return extra


def test_seeds_parse_and_phantoms_make_runs(work):
    for name in SEED_NAMES:
        [image] = load_dicom(SEEDS[name], name=name)
        assert image.pixels.shape == (image.acquisition.rows, image.acquisition.cols)
        if name != "MR_small.dcm":  # 64x64: hazen's five ROIs do not fit, a clear BadUpload
            assert ingest(work, SEEDS[name], name) is not None, name


def test_what_the_fuzzing_found():
    """Inputs that once escaped as ZeroDivisionError, ValueError, zlib.error or struct.error."""
    from mrlab.errors import BadUpload
    from mrlab.ingest.scan import analyse_upload
    from mrlab.scan import scan_messages

    name = SEED_NAMES[0]
    if name == "MR_small.dcm":
        pytest.skip("needs a 256x256 phantom from ../shared/data/mr_snr")

    def analysis(blob):
        return analyse_upload(io.BytesIO(blob), name, "baseline")

    for spacing in (b"1e-300\\1e-300", b"1e308\\1e308"):  # voxel volume or factor underflows to 0
        a = analysis(set_raw(SEEDS[name], "PixelSpacing", spacing))
        assert any(n.startswith("normalised SNR not computed") for n in a.notes), a.notes
    a = analysis(set_raw(SEEDS[name], "PixelSpacing", b"-1\\1"))  # negative spacing: as if absent
    assert all(x != x for x in a.acquisition.pixel_spacing_m) and a.geometry is None
    for date in (b"00010101", b"99991231"):  # outside an MCAP log time (uint64 ns from 1970)
        a = analysis(set_raw(SEEDS[name], "AcquisitionDate", date))
        assert a.series[0].images[0].acquired_ns is None
        assert scan_messages(a, fallback_t0_ns=5)[0][1] == 5
    with pytest.raises(BadUpload, match="cannot be parsed") as ei:  # deflate claimed, body not deflated
        load_dicom(with_transfer_syntax(SEEDS[name], "1.2.840.10008.1.2.1.99"), name=name)
    assert ei.value.context["file"] == name


# -- byte-level mutations -----------------------------------------------------------

seed_names = st.sampled_from(SEED_NAMES)


@FUZZ
@given(st.binary(max_size=3000), st.booleans())
@example(b"", False)
@example(b"\0" * 200, True)
def test_random_bytes(work, data, preamble):
    """Random bytes, with or without a DICOM preamble in front."""
    ingest(work, (b"\0" * 128 + b"DICM" if preamble else b"") + data)


@FUZZ
@given(seed_names, st.data())
def test_truncated(work, name, data):
    blob = SEEDS[name]
    ingest(work, blob[:data.draw(st.integers(0, len(blob) - 1), label="cut")], name)


@FUZZ
@given(seed_names, st.data())
def test_flipped_bytes(work, name, data):
    """A few bytes overwritten, mostly in the header (where they change the structure)."""
    blob = bytearray(SEEDS[name])
    header_end = elements(SEEDS[name])[0x7FE00010][1]
    for _ in range(data.draw(st.integers(1, 12), label="flips")):
        end = header_end if data.draw(st.booleans(), label="in header") else len(blob)
        blob[data.draw(st.integers(0, end - 1), label="at")] = data.draw(st.integers(0, 255), label="byte")
    ingest(work, bytes(blob), name)


# -- header tags rewritten ----------------------------------------------------------

US_TAGS = ["Rows", "Columns", "BitsAllocated", "BitsStored", "HighBit", "PixelRepresentation", "SamplesPerPixel"]
TEXT_TAGS = ["PixelSpacing", "SliceThickness", "ImageOrientationPatient", "ImagePositionPatient", "RescaleSlope",
             "RescaleIntercept", "RepetitionTime", "EchoTime", "FlipAngle", "PixelBandwidth", "NumberOfAverages",
             "MagneticFieldStrength", "NumberOfFrames", "InstanceNumber", "SeriesNumber", "Modality",
             "PhotometricInterpretation", "AcquisitionDate", "AcquisitionTime", "SeriesInstanceUID",
             "ScanningSequence"]
NUMBERS = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                    st.sampled_from(["nan", "NaN", "inf", "-inf", "1e308", "-1e308", "1e-300", "0", "-0", "-1",
                                     "1e400", "", " ", "abc", "1\\2\\3", "\\\\", "65536", "-2147483649"]))
TEXT = st.one_of(NUMBERS, st.lists(NUMBERS, min_size=1, max_size=7).map("\\".join),
                 st.sampled_from(["MR", "CT", "", "MONOCHROME1", "RGB", "PALETTE COLOR", "YBR_FULL", "00010101",
                                  "99991231", "19700101", "20201340", "235960.99999999", "SE\\GR"]),
                 st.binary(max_size=40).map(lambda b: b.decode("latin-1")))


@FUZZ
@given(seed_names, st.sampled_from(US_TAGS),
       st.one_of(st.integers(0, 0xFFFF).map(lambda v: struct.pack("<H", v)),
                 st.sampled_from([b"", b"\0", b"\xff\xff\xff\xff", b"\x00\x00\x00\x00\x00\x00"]),
                 st.none()))
@example(SEED_NAMES[0], "Rows", struct.pack("<H", 0))
@example(SEED_NAMES[0], "Columns", struct.pack("<H", 0))
@example(SEED_NAMES[0], "BitsAllocated", struct.pack("<H", 0))
@example(SEED_NAMES[0], "BitsAllocated", struct.pack("<H", 1))
@example(SEED_NAMES[0], "BitsAllocated", struct.pack("<H", 64))
@example(SEED_NAMES[0], "SamplesPerPixel", struct.pack("<H", 3))
@example(SEED_NAMES[0], "Rows", None)
def test_image_pixel_tags(work, name, keyword, value):
    """Rows, Columns, BitsAllocated... set to any 16-bit value, a wrong length, or removed."""
    ingest(work, set_raw(SEEDS[name], keyword, value), name)


@FUZZ
@given(seed_names, st.sampled_from(TEXT_TAGS), st.one_of(TEXT.map(lambda s: s.encode("latin-1")), st.none()))
@example(SEED_NAMES[0], "PixelSpacing", b"1e-300\\1e-300")  # voxel volume underflows to 0
@example(SEED_NAMES[0], "PixelSpacing", b"1e308\\1e308")  # normalisation factor underflows to 0
@example(SEED_NAMES[0], "PixelSpacing", b"-1\\1")  # negative spacing
@example(SEED_NAMES[0], "PixelSpacing", b"nan\\nan")
@example(SEED_NAMES[0], "AcquisitionDate", b"00010101")  # before 1970: negative log time
@example(SEED_NAMES[0], "AcquisitionDate", b"99991231")  # past 2262: beyond a uint64 of ns
@example(SEED_NAMES[0], "ImageOrientationPatient", b"0\\0\\0\\0\\0\\0")
@example(SEED_NAMES[0], "RescaleSlope", b"1e308")
@example(SEED_NAMES[0], "NumberOfFrames", b"0")
def test_header_text_tags(work, name, keyword, value):
    """Spacing, orientation, timing, rescale, frame count, dates... any text, or removed."""
    ingest(work, set_raw(SEEDS[name], keyword, value), name)


SPACING = st.floats(allow_nan=True, allow_infinity=True) | st.floats(min_value=1e-320, max_value=1e-3) \
    | st.floats(min_value=1e3, max_value=1e308)


@FUZZ
@given(seed_names, SPACING, SPACING, SPACING)
def test_spacing_and_thickness(work, name, row, col, thick):
    """NaN, infinite, tiny, huge or negative pixel spacing and slice thickness run through
    SNR normalisation, geometry and the summary without an arithmetic error."""
    blob = set_raw(SEEDS[name], "PixelSpacing", f"{row!r}\\{col!r}".encode())
    ingest(work, set_raw(blob, "SliceThickness", repr(thick).encode()), name)


# -- pixel data and transfer syntax -------------------------------------------------


@FUZZ
@given(seed_names, st.sampled_from(["drop", "empty", "cut", "extend", "odd"]), st.integers(0, 1 << 17))
def test_pixel_data(work, name, how, n):
    px = SEEDS[name][elements(SEEDS[name])[0x7FE00010][1]:][:elements(SEEDS[name])[0x7FE00010][2]]
    value = {"drop": None, "empty": b"", "cut": px[:n % max(len(px), 1)], "extend": px + bytes(n),
             "odd": px[:-1]}[how]
    ingest(work, set_raw(SEEDS[name], "PixelData", value), name)


TRANSFER_SYNTAXES = ["1.2.840.10008.1.2", "1.2.840.10008.1.2.1", "1.2.840.10008.1.2.1.99", "1.2.840.10008.1.2.2",
                     "1.2.840.10008.1.2.5", "1.2.840.10008.1.2.4.50", "1.2.840.10008.1.2.4.57",
                     "1.2.840.10008.1.2.4.70", "1.2.840.10008.1.2.4.80", "1.2.840.10008.1.2.4.90",
                     "1.2.840.10008.1.2.4.100", "1.2.840.10008.1.2.4.201", "1.2.840.10008.1.2.8.1", "1.2.3.4", ""]


@settings(FUZZ, max_examples=int(40 * SCALE))
@given(seed_names, st.one_of(st.sampled_from(TRANSFER_SYNTAXES),
                             st.text("0123456789.", max_size=64)))
@example(SEED_NAMES[0], "1.2.840.10008.1.2.1.99")  # deflate on an uncompressed body: zlib.error
def test_wrong_transfer_syntax(work, name, uid):
    """The meta header claims a transfer syntax the body is not encoded in."""
    ingest(work, with_transfer_syntax(SEEDS[name], uid), name)


# -- zips of mutated files ----------------------------------------------------------


@settings(FUZZ, max_examples=int(25 * SCALE))
@given(st.lists(st.tuples(seed_names, st.integers(0, 1 << 18), st.integers(0, 255)), min_size=1, max_size=3))
def test_zip_of_mutated_files(work, parts):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for i, (name, at, byte) in enumerate(parts):
            blob = bytearray(SEEDS[name])
            blob[at % len(blob)] = byte
            z.writestr(f"{i}_{name}", bytes(blob))
    ingest(work, buf.getvalue(), "scans.zip")


# -- through the REST upload --------------------------------------------------------


@pytest.fixture(scope="module")
def api(tmp_path_factory):
    """One app over a fresh data folder for every example, and an upload token."""
    from fastapi.testclient import TestClient

    from mrlab.api.app import create_app
    from mrlab.services import Services
    from mrlab.settings import Settings
    from mrlab.store.catalog.tokens import create_token

    svc = Services(Settings(data_dir=tmp_path_factory.mktemp("api") / "data", auto_validate=False))
    bearer, _ = create_token(svc.catalog, "rig", ["read", "upload"])
    try:
        with TestClient(create_app(svc.settings, svc)) as client:
            yield client, {"Authorization": f"Bearer {bearer}"}
    finally:
        svc.shutdown()


def _api_case(draw_name: str, kind: str, n: int, byte: int) -> bytes:
    blob = SEEDS[draw_name]
    if kind == "cut":
        return blob[:n % len(blob)]
    if kind == "flip":
        b = bytearray(blob)
        b[n % elements(blob)[0x7FE00010][1]] = byte
        return bytes(b)
    if kind == "rows":
        return set_raw(blob, "Rows", struct.pack("<H", n & 0xFFFF))
    if kind == "spacing":
        return set_raw(blob, "PixelSpacing", [b"1e-300\\1e-300", b"1e308\\1e308", b"nan\\nan", b"-1\\-1"][n % 4])
    if kind == "date":
        return set_raw(blob, "AcquisitionDate", [b"00010101", b"99991231", b"abcdefgh"][n % 3])
    if kind == "ts":
        return with_transfer_syntax(blob, TRANSFER_SYNTAXES[n % len(TRANSFER_SYNTAXES)])
    return set_raw(blob, "PixelData", None)


@settings(FUZZ, max_examples=int(30 * SCALE))
@given(seed_names, st.sampled_from(["cut", "flip", "rows", "spacing", "date", "ts", "nopixels"]),
       st.integers(0, 1 << 18), st.integers(0, 255))
@example(SEED_NAMES[0], "spacing", 0, 0)
@example(SEED_NAMES[0], "date", 1, 0)
@example(SEED_NAMES[0], "ts", 2, 0)
def test_corrupt_upload_is_4xx_problem(api, name, kind, n, byte):
    client, headers = api
    data = _api_case(name, kind, n, byte)
    r = client.post("/api/v1/runs", headers=headers, data={"rig": "scanner-1", "configuration": "baseline"},
                    files={"file": (name, data, "application/octet-stream")})
    label(f"HTTP {r.status_code}")
    assert r.status_code < 500, r.text
    if r.status_code >= 400:
        assert r.headers["content-type"].startswith("application/problem+json")
        body = r.json()
        assert body["status"] == r.status_code and body["title"] and body["detail"]
        if r.status_code == 422:
            assert str(body.get("file", "")).startswith(name), body
    else:
        assert r.status_code in (200, 201, 202), r.text
