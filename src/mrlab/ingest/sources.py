"""The parse port: every tabular format yields blocks of raw columns, in file order.

`detect_format(path, filename, content_type)` recognises a file by content first (MCAP
magic, DICOM preamble, Parquet magic, zip, JSON) and by name second; `open_source(path,
fmt)` returns a `TabularSource` with the column names and an iterator of blocks, so a
long file streams in bounded memory. Non-tabular formats (MCAP, DICOM) have their own
ingest paths.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from mrlab.errors import BadUpload, UnsupportedMedia

MCAP_MAGIC = b"\x89MCAP0\r\n"
BLOCK_BYTES = 8 << 20
BLOCK_ROWS = 65536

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
    if b"," in head.split(b"\n", 1)[0]:
        return "csv"
    raise UnsupportedMedia("unrecognised content: expected CSV, Parquet, JSON Lines, .mat, MCAP or DICOM", file=filename)


def open_source(path: Path, fmt: str, filename: str) -> TabularSource:
    """A TabularSource for one of TABULAR formats."""
    try:
        opener = _OPENERS[fmt]
    except KeyError:
        raise UnsupportedMedia(f"format {fmt!r} is not tabular", file=filename) from None
    return opener(path, filename)


# -- CSV ---------------------------------------------------------------------------


def _csv(path: Path, filename: str) -> TabularSource:
    import pyarrow as pa
    import pyarrow.csv as pc

    with open(path, "rb") as fh:
        first = fh.readline().decode("utf-8-sig", errors="replace").strip("\r\n")
    delimiter = "\t" if first.count("\t") > first.count(",") else ","
    names = [n.strip().strip('"') for n in first.split(delimiter)]
    if not first or not any(names):
        raise BadUpload("no header row", file=filename, row=0)
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise BadUpload("duplicate column name", file=filename, column=dup)

    def blocks(types: dict[str, str]) -> Iterator[Block]:
        col_types = {n: (pa.int64() if types.get(n) == "i8" else pa.float64()) for n in names}
        opts = dict(
            read_options=pc.ReadOptions(block_size=BLOCK_BYTES, column_names=names, skip_rows=1),
            parse_options=pc.ParseOptions(delimiter=delimiter),
            convert_options=pc.ConvertOptions(column_types=col_types, include_columns=list(types)),
        )
        row = 1
        try:
            reader = pc.open_csv(path, **opts)
            for batch in reader:
                cols = {n: _to_numpy(batch.column(n), types[n]) for n in types}
                yield Block(cols, row)
                row += batch.num_rows
        except pa.ArrowInvalid as exc:
            raise _locate_csv_error(path, names, delimiter, types, filename, row, exc) from None

    return TabularSource(names, blocks)


def _locate_csv_error(path, names, delimiter, types, filename, row, exc) -> BadUpload:
    """Re-read the failing region as text to name the row and column of a bad cell."""
    import pandas as pd

    msg = str(exc)
    try:
        for chunk in pd.read_csv(path, sep=delimiter, dtype=str, chunksize=BLOCK_ROWS, usecols=list(types),
                                 skiprows=range(1, row), keep_default_na=False):
            for n in types:
                vals = chunk[n].str.strip()
                missing = vals.str.lower().isin(["", "nan", "na", "null", "n/a"])
                bad = pd.to_numeric(vals.where(~missing, "0"), errors="coerce").isna()
                if bad.any():
                    i = int(np.flatnonzero(bad.to_numpy())[0])
                    return BadUpload(f"not a number: {vals.iloc[i]!r}", file=filename, row=row + int(chunk.index[i]), column=n)
    except (ValueError, pd.errors.ParserError) as exc2:
        msg = f"{msg}; {exc2}"
    return BadUpload(f"CSV does not parse: {msg}", file=filename)


def _to_numpy(col, kind: str) -> np.ndarray:
    import pyarrow as pa
    import pyarrow.compute as pac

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


def _parquet(path: Path, filename: str) -> TabularSource:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        pf = pq.ParquetFile(path)
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise BadUpload(f"not a readable Parquet file: {exc}", file=filename) from None
    names = list(pf.schema_arrow.names)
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


def _jsonl(path: Path, filename: str) -> TabularSource:
    import json

    with open(path, "rb") as fh:
        for lineno, line in enumerate(fh, 1):
            if line.strip():
                try:
                    first = json.loads(line)
                except ValueError as exc:
                    raise BadUpload(f"not JSON: {exc}", file=filename, row=lineno) from None
                break
        else:
            raise BadUpload("no records", file=filename)
    if not isinstance(first, dict):
        raise BadUpload("each line must be a JSON object of column -> number", file=filename, row=1)
    names = list(first)

    def blocks(types: dict[str, str]) -> Iterator[Block]:
        row = 1
        buf: dict[str, list] = {n: [] for n in types}
        with open(path, "rb") as fh:
            for lineno, line in enumerate(fh, 1):
                if not line.strip():
                    continue
                try:
                    rec = json.loads(line)
                except ValueError as exc:
                    raise BadUpload(f"not JSON: {exc}", file=filename, row=lineno) from None
                if not isinstance(rec, dict):
                    raise BadUpload("line is not a JSON object", file=filename, row=lineno)
                for n in types:
                    v = rec.get(n)
                    if v is not None and not isinstance(v, (int, float)):
                        raise BadUpload(f"not a number: {v!r}", file=filename, row=lineno, column=n)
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


def _mat(path: Path, filename: str) -> TabularSource:
    """MATLAB v5/v7 files: one vector per variable (or one struct of vectors), same length.

    .mat files are not streamable; they are loaded whole (rig .mat logs are small)."""
    import scipy.io

    try:
        raw = scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)
    except Exception as exc:  # noqa: BLE001 - scipy's reader raises many types on garbage input
        raise BadUpload(f"not a readable MATLAB file: {exc}", file=filename) from None
    vars_ = {k: v for k, v in raw.items() if not k.startswith("__")}
    if len(vars_) == 1:
        (only,) = vars_.values()
        if hasattr(only, "_fieldnames"):
            vars_ = {f: getattr(only, f) for f in only._fieldnames}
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


_OPENERS = {"csv": _csv, "parquet": _parquet, "jsonl": _jsonl, "mat": _mat}
