"""Every parser reads within `Limits`: a hostile file (a 64 MB line without a newline, a
32 MB header, 600 columns, a JSON record nested 100,000 deep, a zip or .mat of zeros
that inflates 100s of times) is a BadUpload naming the bound, in bounded time and memory.
Hypothesis checks the two scanners (line lengths, JSON depth) against plain references."""

from __future__ import annotations

import io
import json
import threading
import time
import zipfile
from pathlib import Path

import numpy as np
import psutil
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mrlab.errors import BadUpload
from mrlab.ingest.columns import map_columns
from mrlab.ingest.limits import Limits
from mrlab.ingest.scan import check_archive
from mrlab.ingest.sources import BoundedLines, LineTooLong, _check_depth, check_mat, detect_format, open_source
from mrlab.ingest.tabular import TimeBase, iter_frames

MiB = 1 << 20


class Peak:
    """Wall time and the RSS rise of this process while the block runs (sampled at 5 ms)."""

    def __enter__(self):
        self.proc = psutil.Process()
        self.base = self.peak = self.proc.memory_info().rss
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._watch, daemon=True)
        self.thread.start()
        self.t0 = time.process_time()  # CPU seconds of the process: bounds hold on a loaded machine
        return self

    def _watch(self):
        while not self.stop.is_set():
            self.peak = max(self.peak, self.proc.memory_info().rss)
            time.sleep(0.005)

    def __exit__(self, *exc):
        self.seconds = time.process_time() - self.t0
        self.stop.set()
        self.thread.join()
        self.rise_mb = (self.peak - self.base) / MiB
        return False


def ingest(path: Path, limits: Limits = Limits()) -> int:
    """The whole tabular read of the pipeline (format, header, column map, every block)."""
    fmt = detect_format(path, path.name)
    src = open_source(path, fmt, path.name, limits)
    maps = map_columns(src.names, file=path.name)
    return sum(1 for _ in iter_frames(src, maps, file=path.name, timebase=TimeBase(None, 0)))


def refused(path: Path, limits: Limits = Limits()) -> BadUpload:
    with pytest.raises(BadUpload) as err:
        ingest(path, limits)
    return err.value


def test_a_64_mb_line_without_newline_is_refused_after_one_block(tmp_path):
    p = tmp_path / "line.csv"
    with open(p, "wb") as fh:
        fh.write(b"t_s,slave_q1_mm\n0,1\n")
        for _ in range(64):
            fh.write(b"1" * MiB)
    with Peak() as m:
        err = refused(p)
    assert err.context["row"] == 2 and "MRLAB_MAX_LINE_BYTES" in err.reason
    assert m.seconds < 5 and m.rise_mb < 120, (m.seconds, m.rise_mb)


def test_a_long_line_after_good_rows_names_its_row(tmp_path):
    p = tmp_path / "late.csv"
    rows = "".join(f"{i / 1000:.3f},{i}\n" for i in range(50_000))
    p.write_bytes(b"t_s,slave_q1_mm\n" + rows.encode() + b"9" * (2 * MiB) + b",1\n")
    err = refused(p)
    assert err.context["row"] == 50_001


def test_a_32_mb_header_is_refused_reading_64_kib(tmp_path):
    p = tmp_path / "head.csv"
    p.write_bytes(b"x" * (32 * MiB) + b"\n0,1\n")
    warm = tmp_path / "warm.csv"  # the same refusal on a small file first: a first call's imports are not the parser's memory
    warm.write_bytes(b"x" * (128 * 1024) + b"\n0,1\n")
    refused(warm)
    with Peak() as m:
        err = refused(p)
    assert err.context["row"] == 0 and "MRLAB_MAX_HEADER_BYTES" in err.reason
    assert m.seconds < 1 and m.rise_mb < 20
    assert len(err.detail) < 2000


@pytest.mark.parametrize("fmt", ["csv", "jsonl", "parquet", "mat"])
def test_too_many_columns(tmp_path, fmt):
    names = ["t_s"] + [f"c{i}" for i in range(600)]
    p = tmp_path / f"wide.{fmt}"
    if fmt == "csv":
        p.write_text(",".join(names) + "\n" + ",".join("0" for _ in names) + "\n")
    elif fmt == "jsonl":
        p.write_text(json.dumps({n: 0 for n in names}) + "\n")
    elif fmt == "parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        pq.write_table(pa.table({n: [0.0] for n in names}), p)
    else:
        import scipy.io

        scipy.io.savemat(p, {n: np.zeros(2) for n in names})
    err = refused(p)
    assert "MRLAB_MAX_COLUMNS" in err.reason
    assert ("more than 512 variables" if fmt == "mat" else "601 columns") in err.reason


def test_json_nested_100000_deep_is_a_bad_upload_not_a_recursion_error(tmp_path):
    p = tmp_path / "deep.jsonl"
    p.write_bytes(b'{"t_s": 0, "slave_q1_mm": ' + b"[" * 100_000 + b"]" * 100_000 + b"}\n")
    with Peak() as m:
        err = refused(p)
    assert err.context["row"] == 1 and "MRLAB_MAX_JSON_DEPTH" in err.reason
    assert m.seconds < 1


def test_a_jsonl_line_past_the_bound(tmp_path):
    p = tmp_path / "long.jsonl"
    p.write_bytes(b'{"t_s": 0, "slave_q1_mm": 1}\n{"t_s": 0.001, "slave_q1_mm": ' + b"1" * (2 * MiB) + b"}\n")
    err = refused(p)
    assert err.context["row"] == 2 and "MRLAB_MAX_LINE_BYTES" in err.reason


def test_a_zip_of_200_mib_zeros_is_refused_from_its_directory(tmp_path):
    p = tmp_path / "img.zip"
    with zipfile.ZipFile(p, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as z, \
            z.open("img.dcm", "w", force_zip64=True) as fh:
        for _ in range(200):
            fh.write(bytes(MiB))
    assert p.stat().st_size < MiB
    with Peak() as m, pytest.raises(BadUpload) as err:
        check_archive(p, p.name)
    assert "MRLAB_MAX_COMPRESSION_RATIO" in err.value.reason
    assert m.seconds < 0.5 and m.rise_mb < 10


def test_a_zip_past_the_byte_bound(tmp_path):
    p = tmp_path / "big.zip"
    rng = np.random.default_rng(0)
    with zipfile.ZipFile(p, "w", zipfile.ZIP_STORED) as z:
        for i in range(3):
            z.writestr(f"{i}.dcm", rng.bytes(MiB))
    check_archive(p, p.name)  # 3 MiB of noise: within the defaults
    with pytest.raises(BadUpload, match="MRLAB_MAX_DECOMPRESSED_BYTES"):
        check_archive(p, p.name, Limits(decompressed_bytes=2 * MiB))


def test_a_mat_of_zeros_is_refused_while_inflating(tmp_path):
    import scipy.io

    p = tmp_path / "bomb.mat"
    scipy.io.savemat(p, {"t_s": np.zeros(12_000_000), "slave_q1_mm": np.zeros(10)}, do_compression=True)
    assert p.stat().st_size < MiB  # 96 MB of doubles
    with Peak() as m:
        err = refused(p)
    assert "decompression bomb" in err.reason
    assert m.seconds < 3 and m.rise_mb < 100, (m.seconds, m.rise_mb)


def test_a_compressed_mat_within_bounds_still_reads(tmp_path):
    import scipy.io

    p = tmp_path / "ok.mat"
    t = np.arange(5000) / 1000
    scipy.io.savemat(p, {"t_s": t, "slave_q1_mm": np.sin(t)}, do_compression=True)
    check_mat(p, p.name, Limits())
    assert ingest(p) == 1


def test_a_parquet_file_that_decodes_too_far(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    p = tmp_path / "zeros.parquet"
    pq.write_table(pa.table({"t_s": np.zeros(1_000_000), "slave_q1_mm": np.zeros(1_000_000)}), p)
    small = Limits(decompressed_bytes=64 * MiB, ratio_floor_bytes=MiB)
    err = refused(p, small)
    assert "Parquet data" in err.reason and "MRLAB_MAX_COMPRESSION_RATIO" in err.reason


# -- the scanners against references -------------------------------------------------


def _reference_first_long(data: bytes, line_bytes: int, header_bytes: int) -> int | None:
    for i, line in enumerate(data.split(b"\n"), 1):
        if len(line) > (header_bytes if i == 1 else line_bytes):
            return i
    return None


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(lines=st.lists(st.integers(0, 40), max_size=30), line_bytes=st.integers(1, 30), header_bytes=st.integers(1, 30),
       chunk=st.integers(1, 17))
def test_bounded_lines_finds_the_first_long_line(tmp_path, lines, line_bytes, header_bytes, chunk):
    data = b"\n".join(b"x" * n for n in lines)
    p = tmp_path / "f.csv"
    p.write_bytes(data)
    want = _reference_first_long(data, line_bytes, header_bytes)
    reader = BoundedLines(p, line_bytes=line_bytes, header_bytes=header_bytes)
    got = None
    try:
        buf = bytearray(chunk)
        while reader.readinto(buf):
            pass
    except LineTooLong as exc:
        got = exc.lineno
    finally:
        reader.close()
    assert got == want


def _depth(value) -> int:
    if isinstance(value, dict):
        return 1 + max(map(_depth, value.values()), default=0)
    if isinstance(value, list):
        return 1 + max(map(_depth, value), default=0)
    return 0


json_values = st.recursive(st.none() | st.integers() | st.floats(allow_nan=False) | st.text("[]{}\"\\ab:,", max_size=6),
                           lambda kids: st.lists(kids, max_size=3) | st.dictionaries(st.text("[]{}\"\\ab", max_size=4), kids,
                                                                                     max_size=3), max_leaves=25)


@settings(max_examples=300, deadline=None)
@given(value=json_values, limit=st.integers(1, 8))
def test_depth_check_agrees_with_the_parsed_depth(value, limit):
    line = json.dumps(value).encode()
    try:
        _check_depth(line, limit, "f.jsonl", 1)
        refused_ = False
    except BadUpload:
        refused_ = True
    assert refused_ == (_depth(value) > limit)


def test_zip_check_reads_from_an_open_file_and_leaves_its_position():
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("a.dcm", b"x" * 100)
    buf.seek(7)
    check_archive(buf, "a.zip")
    assert buf.tell() == 7


def test_a_dicom_header_claiming_terabytes_of_pixels_is_refused_before_decoding(tmp_path):
    import pydicom
    from pydicom.data import get_testdata_file

    from mrlab.scan import load_dicom

    src = get_testdata_file("MR_small_RLE.dcm", download=False)
    if src is None:
        pytest.skip("pydicom test file MR_small_RLE.dcm not installed")
    ds = pydicom.dcmread(src)
    ds.Rows, ds.Columns, ds.NumberOfFrames = 65535, 65535, 1000  # a few KB of RLE claiming 8.6 TB
    p = tmp_path / "huge.dcm"
    ds.save_as(p)
    with Peak() as m, pytest.raises(BadUpload) as err:
        load_dicom(p, name="huge.dcm")
    assert err.value.context["field"] == "PixelData" and "byte limit" in err.value.reason
    assert m.seconds < 2 and m.rise_mb < 50
