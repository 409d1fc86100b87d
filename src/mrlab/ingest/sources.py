"""The parse port: every tabular format yields blocks of raw columns, in file order.

`detect_format(path, filename, content_type)` recognises a file by content first (MCAP
magic, DICOM preamble, Parquet magic, zip, JSON) and by name second; `open_source(path,
fmt, filename, limits)` returns a `TabularSource` with the column names and an iterator of
blocks, so a long file streams in bounded memory. Every read is bounded by `Limits` (line
and header bytes, columns, JSON depth, inflated bytes): a hostile file is refused with a
BadUpload before it costs more than a block of memory. Non-tabular formats (MCAP, DICOM)
have their own ingest paths.
"""

from __future__ import annotations

import io
import json
import os
import re
import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mrlab import progress
from mrlab.errors import BadUpload, UnsupportedMedia, clip
from mrlab.ingest.dialect import Dialect, sniff
from mrlab.ingest.limits import DEFAULT, Limits

MCAP_MAGIC = b"\x89MCAP0\r\n"
BLOCK_BYTES = 8 << 20
BLOCK_ROWS = 65536
SNIFF_BYTES = 16384  # data bytes after the header the dialect is judged by

TABULAR = ("csv", "parquet", "jsonl", "mat")
FORMATS = TABULAR + ("mcap", "dicom", "zip")


@dataclass
class Block:
    """Raw columns of consecutive rows; `first_row` is the 1-based data row of row 0."""

    columns: dict[str, np.ndarray]
    first_row: int

    def __len__(self) -> int:
        return len(next(iter(self.columns.values()))) if self.columns else 0


@dataclass
class TabularSource:
    """A parsed header and a block iterator."""

    names: list[str]
    blocks: Callable[[dict[str, str]], Iterator[Block]]  # arg: source column -> "f8" | "i8"


def detect_format(path: Path, filename: str, content_type: str | None = None) -> str:
    """The upload's format, from its first bytes, then its name, then its content type."""
    with open(path, "rb") as fh:
        head = fh.read(4096)
    name = filename.lower()
    if not head:
        raise BadUpload("empty file", file=filename)
    if head.startswith(MCAP_MAGIC):
        return "mcap"
    if len(head) >= 132 and head[128:132] == b"DICM":
        return "dicom"
    if head.startswith(b"PAR1"):
        return "parquet"
    if head.startswith(b"PK\x03\x04"):
        return "zip"
    if head.startswith(b"MATLAB") or name.endswith(".mat"):
        return "mat"
    if head.startswith(b"\x89HDF"):
        raise UnsupportedMedia("MATLAB v7.3 (HDF5) files are not read: save with -v7", file=filename)
    stripped = head.lstrip()
    if stripped.startswith(b"{") or name.endswith((".jsonl", ".ndjson")):
        return "jsonl"
    if name.endswith((".csv", ".tsv", ".txt")) or (content_type or "").startswith("text/csv"):
        return "csv"
    if name.endswith((".dcm", ".ima")):
        return "dicom"
    try:
        head.decode("utf-8")
    except UnicodeDecodeError:
        raise UnsupportedMedia(
            "unrecognised binary content: expected CSV, Parquet, JSON Lines, MATLAB .mat, MCAP or DICOM",
            file=filename,
        ) from None
    if any(d in head.split(b"\n", 1)[0] for d in (b",", b";", b"\t")):
        return "csv"
    raise UnsupportedMedia("unrecognised content: expected CSV, Parquet, JSON Lines, .mat, MCAP or DICOM", file=filename)


def open_source(path: Path, fmt: str, filename: str, limits: Limits = DEFAULT) -> TabularSource:
    """A TabularSource for one of TABULAR formats, reading within `limits`."""
    try:
        opener = _OPENERS[fmt]
    except KeyError:
        raise UnsupportedMedia(f"format {fmt!r} is not tabular", file=filename) from None
    return opener(path, filename, limits)


def _read_line(fh, limit: int, *, what: str, setting: str, filename: str, row: int) -> bytes:
    """One line of at most `limit` bytes (newline excluded); a longer one is refused
    having read `limit` + 1 bytes, never the whole line."""
    line = fh.readline(limit + 2)
    body = line.rstrip(b"\r\n")
    if len(body) > limit:
        raise BadUpload(f"{what} longer than {limit} bytes ({setting})", file=filename, row=row)
    return line


class LineTooLong(Exception):
    """Raised by `BoundedLines` from inside the CSV reader; `lineno` is 1-based."""

    def __init__(self, lineno: int, limit: int) -> None:
        super().__init__(f"line {lineno} is longer than {limit} bytes")
        self.lineno, self.limit = lineno, limit


class BoundedLines(io.RawIOBase):
    """A file the CSV reader pulls blocks from, refusing the first line longer than its
    bound as the bytes go by (the header line has its own bound), so a 1 GB line without a
    newline costs one block of memory, not the line."""

    def __init__(self, path: Path, *, line_bytes: int, header_bytes: int) -> None:
        super().__init__()
        self._fh = open(path, "rb")
        self._size, self._read = os.fstat(self._fh.fileno()).st_size, 0
        self._report = progress.bound()  # pyarrow reads from its own threads
        self._line_bytes, self._header_bytes = line_bytes, header_bytes
        self._lines = 0  # newlines seen
        self._run = 0  # bytes since the last newline
        self._eq = np.empty(0, dtype=bool)  # reused for each chunk's newline test: no fresh pages per block

    def readable(self) -> bool:
        return True

    def readinto(self, buf) -> int:
        n = self._fh.readinto(buf)
        if n:
            self._scan(np.frombuffer(buf, dtype=np.uint8, count=n))
            self._read += n
            self._report("ingest", self._read, self._size, "B")
        return n

    def close(self) -> None:
        self._fh.close()
        super().close()

    def _limit(self, lineno: int) -> int:
        return self._header_bytes if lineno == 1 else self._line_bytes

    def _scan(self, chunk: np.ndarray) -> None:
        if self._eq.size < chunk.size:
            self._eq = np.empty(chunk.size, dtype=bool)
        eq = self._eq[: chunk.size]
        np.equal(chunk, 10, out=eq)
        nl = np.flatnonzero(eq)
        if nl.size == 0:
            self._run += chunk.size
            if self._run > self._limit(self._lines + 1):
                raise LineTooLong(self._lines + 1, self._limit(self._lines + 1))
            return
        if self._run + int(nl[0]) > self._limit(self._lines + 1):
            raise LineTooLong(self._lines + 1, self._limit(self._lines + 1))
        gaps = np.diff(nl) - 1  # lengths of the lines that start and end in this chunk
        if gaps.size and int(gaps.max()) > self._line_bytes:
            k = int(np.argmax(gaps > self._line_bytes))
            raise LineTooLong(self._lines + 2 + k, self._line_bytes)
        self._lines += int(nl.size)
        self._run = chunk.size - int(nl[-1]) - 1
        if self._run > self._limit(self._lines + 1):
            raise LineTooLong(self._lines + 1, self._limit(self._lines + 1))


# -- CSV ---------------------------------------------------------------------------


def _csv(path: Path, filename: str, limits: Limits) -> TabularSource:
    import pyarrow as pa  # deferred: start-up time (issue 19), loads pyarrow only when used
    import pyarrow.csv as pc  # deferred: start-up time (issue 19), loads pyarrow only when used

    with open(path, "rb") as fh:
        raw = _read_line(fh, limits.header_bytes, what="header line", setting="MRLAB_MAX_HEADER_BYTES",
                         filename=filename, row=0)
        sample = fh.read(SNIFF_BYTES).decode("utf-8", errors="replace").splitlines()[:-1] or []
    first = raw.decode("utf-8-sig", errors="replace").strip("\r\n")
    dialect = sniff(first, sample)
    delimiter = dialect.delimiter
    if first.count(delimiter) >= limits.columns:
        limits.check_columns(first.count(delimiter) + 1, file=filename)
    names = [n.strip().strip('"') for n in first.split(delimiter)]
    if not first or not any(names):
        raise BadUpload("no header row", file=filename, row=0)
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise BadUpload("duplicate column name", file=filename, column=dup)

    def blocks(types: dict[str, str]) -> Iterator[Block]:
        col_types = {n: (pa.int64() if types.get(n) == "i8" else pa.float64()) for n in names}
        opts = dict(
            read_options=pc.ReadOptions(block_size=_block_bytes(limits), column_names=names, skip_rows=1),
            parse_options=pc.ParseOptions(delimiter=delimiter),
            convert_options=pc.ConvertOptions(column_types=col_types, include_columns=list(types),
                                              decimal_point=dialect.decimal),
        )
        row = 1
        bounded = BoundedLines(path, line_bytes=limits.line_bytes, header_bytes=limits.header_bytes)
        try:
            reader = pc.open_csv(bounded, **opts)
            for batch in reader:
                cols = {n: _to_numpy(batch.column(n), types[n]) for n in types}
                yield Block(cols, row)
                row += batch.num_rows
        except LineTooLong as exc:
            raise BadUpload(f"line longer than {exc.limit} bytes (MRLAB_MAX_LINE_BYTES)", file=filename,
                            row=exc.lineno - 1) from None
        except pa.ArrowInvalid as exc:
            raise _locate_csv_error(path, names, dialect, types, filename, row, exc, limits) from None
        finally:
            bounded.close()

    return TabularSource(names, blocks)


def _block_bytes(limits: Limits) -> int:
    """pyarrow's CSV block: a row must fit in one, so it is what bounds a line's memory."""
    return max(BLOCK_BYTES, limits.line_bytes + 1)


_MISSING = ("", "nan", "na", "null", "n/a")


def _locate_csv_error(path, names, dialect: Dialect, types, filename, row, exc, limits: Limits) -> BadUpload:
    """Name the row and column of a cell pyarrow refused, re-reading the columns as text
    block by block (memory bounded by the block size, never the file)."""
    import pyarrow as pa  # deferred: start-up time (issue 19), loads pyarrow only when used
    import pyarrow.csv as pc  # deferred: start-up time (issue 19), loads pyarrow only when used

    msg = str(exc)
    if "straddl" in msg:
        return BadUpload(f"a line is longer than the parser's {_block_bytes(limits)} byte block", file=filename)
    at = 1
    try:
        reader = pc.open_csv(path, read_options=pc.ReadOptions(block_size=_block_bytes(limits), column_names=names,
                                                                skip_rows=1),
                             parse_options=pc.ParseOptions(delimiter=dialect.delimiter),
                             convert_options=pc.ConvertOptions(column_types={n: pa.string() for n in types},
                                                               include_columns=list(types), strings_can_be_null=False))
        for batch in reader:
            if at + batch.num_rows > row:
                hits = [(hit, n) for n in types
                        if (hit := _first_non_number(batch.column(n).to_pylist(), dialect.decimal))]
                if hits:
                    (i, cell), n = min(hits)
                    return BadUpload(f"not a number: {clip(repr(cell))}", file=filename, row=at + i, column=n)
            at += batch.num_rows
    except pa.ArrowInvalid as exc2:
        msg = str(exc2)
    return BadUpload(f"CSV does not parse: {msg}", file=filename)


def _first_non_number(cells: list[str], decimal: str = ".") -> tuple[int, str] | None:
    """(index, cell) of the first cell that is neither a number (with `decimal` as its
    decimal mark) nor a missing-value mark."""
    for i, cell in enumerate(cells):
        v = cell.strip()
        if decimal != ".":
            if "." in v:
                return i, v
            v = v.replace(decimal, ".")
        if v.lower() in _MISSING:
            continue
        try:
            if "_" in v:  # Python reads 1_000, the CSV parser does not
                raise ValueError(v)
            float(v)
        except ValueError:
            return i, v
    return None


def _plain_view(col, dtype: np.dtype) -> np.ndarray | None:
    """A zero-copy numpy view of a null-free Arrow array of `dtype`, else None. Read from
    the data buffer directly: pyarrow's `to_numpy` imports pandas (~0.5 s CPU) to look for
    extension types a parsed CSV column never has."""
    if col.null_count or col.type.bit_width != dtype.itemsize * 8 or col.type.id != _ARROW_IDS.get(dtype.char):
        return None
    return np.frombuffer(col.buffers()[1], dtype=dtype, count=len(col), offset=col.offset * dtype.itemsize)


_ARROW_IDS: dict[str, int] = {}


def _to_numpy(col, kind: str) -> np.ndarray:
    import pyarrow as pa  # deferred: start-up time (issue 19), loads pyarrow only when used

    if not _ARROW_IDS:
        _ARROW_IDS.update({"d": pa.float64().id, "q": pa.int64().id})
    view = _plain_view(col, np.dtype(np.int64 if kind == "i8" else np.float64))
    if view is not None:
        return view
    import pyarrow.compute as pac  # deferred: start-up time (issue 19), loads pyarrow only when used

    if kind == "i8":
        if col.null_count:
            return np.where(col.is_null().to_numpy(zero_copy_only=False), np.iinfo(np.int64).min,
                            col.fill_null(0).to_numpy(zero_copy_only=False))
        return col.to_numpy(zero_copy_only=False).astype(np.int64, copy=False)
    if col.type != pa.float64():
        col = pac.cast(col, pa.float64())
    if col.null_count:
        col = col.fill_null(float("nan"))
    return col.to_numpy(zero_copy_only=True)  # a view of the Arrow buffer: no copy


# -- Parquet -----------------------------------------------------------------------


def _parquet(path: Path, filename: str, limits: Limits) -> TabularSource:
    import pyarrow as pa  # deferred: start-up time (issue 19), loads pyarrow only when used
    import pyarrow.parquet as pq  # deferred: start-up time (issue 19), loads pyarrow only when used

    try:
        pf = pq.ParquetFile(path)
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise BadUpload(f"not a readable Parquet file: {exc}", file=filename) from None
    names = list(pf.schema_arrow.names)
    limits.check_columns(len(names), file=filename)
    # batches stream (memory bounded), but run-length or dictionary pages can stand for far
    # more rows than their bytes: bound the decoded size (8 bytes a cell) by the ratio
    decoded = pf.metadata.num_rows * max(1, len(names)) * 8
    limits.check_ratio(decoded, max(1, path.stat().st_size), file=filename, what="Parquet data")
    for n in names:
        t = pf.schema_arrow.field(n).type
        if not (pa.types.is_integer(t) or pa.types.is_floating(t) or pa.types.is_boolean(t) or pa.types.is_null(t)):
            raise BadUpload(f"column type {t} is not numeric", file=filename, column=n)

    def blocks(types: dict[str, str]) -> Iterator[Block]:
        row = 1
        try:
            for batch in pf.iter_batches(batch_size=BLOCK_ROWS, columns=list(types)):
                yield Block({n: _to_numpy(batch.column(n), types[n]) for n in types}, row)
                row += batch.num_rows
        except (pa.ArrowException, OSError, ValueError) as exc:
            raise BadUpload(f"Parquet data does not read: {exc}", file=filename, row=row) from None

    return TabularSource(names, blocks)


# -- JSON Lines --------------------------------------------------------------------


def _json_lines(path: Path, filename: str, limits: Limits) -> Iterator[tuple[int, object]]:
    """(line number, parsed value) of every non-blank line, each line and its nesting bounded."""

    with open(path, "rb") as fh:
        lineno = 0
        while True:
            lineno += 1
            line = _read_line(fh, limits.line_bytes, what="line", setting="MRLAB_MAX_LINE_BYTES",
                              filename=filename, row=lineno)
            if not line:
                return
            if not line.strip():
                continue
            if b"[" in line or line.count(b"{") > 1:
                _check_depth(line, limits.json_depth, filename, lineno)
            try:
                value = json.loads(line)
            except (ValueError, RecursionError) as exc:
                raise BadUpload(f"not JSON: {exc}", file=filename, row=lineno) from None
            yield lineno, value


_JSON_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"')  # a JSON string, escapes included


def _check_depth(line: bytes, limit: int, filename: str, lineno: int) -> None:
    """Refuse a line nested deeper than `limit` before json parses it (json recurses per
    level; a line of 100,000 '[' is a RecursionError, not a record)."""
    bare = np.frombuffer(_JSON_STRING.sub(b'""', line), dtype=np.uint8)
    step = (bare == ord("{")).astype(np.int32) + (bare == ord("[")) - (bare == ord("}")) - (bare == ord("]"))
    depth = int(np.cumsum(step).max(initial=0))
    if depth > limit:
        raise BadUpload(f"JSON nested {depth} levels deep, more than {limit} (MRLAB_MAX_JSON_DEPTH): a record is "
                        "one flat object of column -> number", file=filename, row=lineno)


def _jsonl(path: Path, filename: str, limits: Limits) -> TabularSource:
    for lineno, first in _json_lines(path, filename, limits):  # noqa: B007 (the first record, kept)
        break
    else:
        raise BadUpload("no records", file=filename)
    if not isinstance(first, dict):
        raise BadUpload("each line must be a JSON object of column -> number", file=filename, row=lineno)
    limits.check_columns(len(first), file=filename)
    names = list(first)

    def blocks(types: dict[str, str]) -> Iterator[Block]:
        row = 1
        buf: dict[str, list] = {n: [] for n in types}
        for lineno, rec in _json_lines(path, filename, limits):
            if not isinstance(rec, dict):
                raise BadUpload("line is not a JSON object", file=filename, row=lineno)
            for n in types:
                v = rec.get(n)
                if v is not None and not isinstance(v, (int, float)):
                    raise BadUpload(f"not a number: {clip(repr(v))}", file=filename, row=lineno, column=n)
                buf[n].append(float("nan") if v is None else v)
            extra = set(rec) - set(names)
            if extra:
                raise BadUpload("column not in the first record", file=filename, row=lineno, column=sorted(extra)[0])
            if len(buf[next(iter(types))]) >= BLOCK_ROWS:
                yield Block(_lists_to_numpy(buf, types), row)
                row += BLOCK_ROWS
                buf = {n: [] for n in types}
        if buf[next(iter(types))]:
            yield Block(_lists_to_numpy(buf, types), row)

    return TabularSource(names, blocks)


def _lists_to_numpy(buf: dict[str, list], types: dict[str, str]) -> dict[str, np.ndarray]:
    out = {}
    for n, vals in buf.items():
        if types[n] == "i8":
            out[n] = np.array([np.iinfo(np.int64).min if v != v else int(v) for v in vals], dtype=np.int64)
        else:
            out[n] = np.asarray(vals, dtype=np.float64)
    return out


# -- MATLAB .mat -------------------------------------------------------------------


def _mat(path: Path, filename: str, limits: Limits) -> TabularSource:
    """MATLAB v5/v7 files: one vector per variable (or one struct of vectors), same length.

    .mat files are not streamable; they are loaded whole (rig .mat logs are small), after a
    scan that bounds what their compressed elements inflate to."""
    import scipy.io  # deferred: start-up time (issue 19), loads scipy only when used

    check_mat(path, filename, limits)
    try:
        raw = scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)
    except Exception as exc:
        raise BadUpload(f"not a readable MATLAB file: {exc}", file=filename) from None
    vars_ = {k: v for k, v in raw.items() if not k.startswith("__")}
    if len(vars_) == 1:
        (only,) = vars_.values()
        if hasattr(only, "_fieldnames"):
            vars_ = {f: getattr(only, f) for f in only._fieldnames}
    limits.check_columns(len(vars_), file=filename)
    cols: dict[str, np.ndarray] = {}
    for k, v in vars_.items():
        arr = np.asarray(v)
        if arr.ndim == 0 and np.issubdtype(arr.dtype, np.number):
            arr = arr.reshape(1)  # squeeze_me turns a 1-sample vector into a scalar
        if arr.ndim != 1 or not np.issubdtype(arr.dtype, np.number):
            raise BadUpload(f"variable is not a numeric vector (shape {arr.shape}, {arr.dtype})", file=filename, column=k)
        cols[k] = arr
    lengths = {len(v) for v in cols.values()}
    if len(lengths) > 1:
        raise BadUpload(f"variables have different lengths {sorted(lengths)}", file=filename)
    names = list(cols)

    def blocks(types: dict[str, str]) -> Iterator[Block]:
        n = lengths.pop() if lengths else 0
        for start in range(0, n, BLOCK_ROWS):
            yield Block({k: cols[k][start:start + BLOCK_ROWS].astype(np.int64 if types[k] == "i8" else np.float64)
                         for k in types}, start + 1)

    return TabularSource(names, blocks)


MI_COMPRESSED = 15  # MATLAB v5 data type of a zlib-compressed element


def check_mat(path: Path, filename: str, limits: Limits) -> None:
    """Walk a v5/v7 .mat file's top-level elements and inflate each compressed one in 1 MiB
    steps, counting, so a bomb is refused after at most its budget (CPU and memory bounded);
    too many variables are refused on the way. v4 files hold no compression: nothing to do."""

    stored = max(1, path.stat().st_size)
    with open(path, "rb") as fh:
        head = fh.read(128)
        if len(head) < 128 or not head.startswith(b"MATLAB 5.0") or head[126:128] not in (b"IM", b"MI"):
            return
        endian = "<" if head[126:128] == b"IM" else ">"
        inflated, elements = 0, 0
        while len(tag := fh.read(8)) == 8:
            dtype, nbytes = struct.unpack(endian + "II", tag)
            if dtype >> 16:  # small data element: its data sits in the tag's second word
                continue
            elements += 1
            if elements > limits.columns:
                raise BadUpload(f"more than {limits.columns} variables (MRLAB_MAX_COLUMNS)", file=filename)
            if dtype != MI_COMPRESSED:
                inflated += nbytes
                fh.seek(nbytes + (-nbytes % 8), 1)
                continue
            z, left = zlib.decompressobj(), nbytes
            while left > 0 and not z.eof:
                buf = fh.read(min(1 << 20, left))
                if not buf:
                    break
                left -= len(buf)
                while buf and not z.eof:
                    try:
                        out = z.decompress(buf, 1 << 20)
                    except zlib.error:
                        return  # scipy names the corruption
                    inflated += len(out)
                    limits.check_inflated(inflated, stored, file=filename, what="MATLAB file")
                    buf = z.unconsumed_tail
            fh.seek(left, 1)
        limits.check_inflated(inflated, stored, file=filename, what="MATLAB file")


_OPENERS = {"csv": _csv, "parquet": _parquet, "jsonl": _jsonl, "mat": _mat}
