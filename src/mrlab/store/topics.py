"""Windowed, decimated reads of one topic of a run, for plots and exports.

The window is in seconds since the run's first sample; the MCAP chunk index limits the
read to the chunks that overlap it. Decimation (min/max or LTTB) keeps plots honest."""

from __future__ import annotations

import io
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mrlab import progress
from mrlab.errors import CorruptMcap
from mrlab.store.decimate import lttb, minmax
from mrlab.store.mcap.reader import McapFile, read_topic
from mrlab.store.runfile import FIELDS_KEY


@dataclass
class TopicWindow:
    t_s: np.ndarray
    columns: dict[str, np.ndarray]
    total: int
    method: str | None

    @property
    def count(self) -> int:
        return int(self.t_s.shape[0])

    def to_csv(self, header: bool = True) -> str:
        import pandas as pd  # deferred: start-up time (issue 19), loads pandas only when used

        df = pd.DataFrame({"t_s": self.t_s, **self.columns})
        return df.to_csv(index=False, header=header, float_format="%.9g")

    def to_arrow(self) -> bytes:
        import pyarrow as pa  # deferred: start-up time (issue 19), loads pyarrow only when used

        table = pa.table({"t_s": self.t_s, **self.columns})
        sink = io.BytesIO()
        with pa.ipc.new_stream(sink, table.schema) as w:
            w.write_table(table)
        return sink.getvalue()


def _recorded_fields(path: Path, topic: str) -> set[str] | None:
    """The fields of `topic` the source had (the run's `fields:<topic>` metadata), None if
    not recorded: run files older than the `optional` fields carry absent ones as zeros."""

    try:  # metadata only: no per-channel first/last times (a read per chunk, remote on S3)
        with McapFile(path, channel_times=False) as mf:
            listed = mf.summary.metadata_dict.get(FIELDS_KEY + topic)
    except CorruptMcap:
        return None
    return None if listed is None else {f for f in listed.split(",") if f}


def read_window(
    path: Path,
    topic: str,
    *,
    run_start_ns: int,
    start_s: float | None = None,
    end_s: float | None = None,
    max_points: int | None = None,
    method: str = "minmax",
) -> TopicWindow:
    """Samples of `topic` in [start_s, end_s), decimated to at most `max_points` per column."""
    start_ns = None if start_s is None else run_start_ns + int(round(start_s * 1e9))
    end_ns = None if end_s is None else run_start_ns + int(round(end_s * 1e9))
    frame = read_topic(path, topic, start_ns=start_ns, end_ns=end_ns)
    t_s = (frame.t_ns - run_start_ns) / 1e9
    total = len(frame)
    recorded = _recorded_fields(path, topic)
    numeric = {k: np.asarray(v) for k, v in frame.columns.items() if recorded is None or k in recorded}
    if max_points is None or total <= max_points:
        return TopicWindow(t_s, numeric, total, None)
    floats = {k: v.astype(np.float64) for k, v in numeric.items() if np.issubdtype(v.dtype, np.number)}
    if not floats:
        idx = np.linspace(0, total - 1, max_points).round().astype(np.int64)
        return TopicWindow(t_s[idx], {k: v[idx] for k, v in numeric.items()}, total, "stride")
    # one index set for all columns: the union of each column's picks, capped to max_points
    picks = []

    fn = minmax if method == "minmax" else lttb
    # each decimator needs a few points per column (minmax 4, lttb 3); the union is capped below
    per = max(4 if method == "minmax" else 3, max_points // max(1, len(floats)))
    for v in floats.values():
        if np.isnan(v).any():  # a recorded NaN (an uploaded MCAP may hold one): even strides, not peaks
            picks.append(np.linspace(0, total - 1, min(per, total)).round().astype(np.int64))
        else:
            picks.append(_indices(fn, t_s, v, per))
    idx = np.unique(np.concatenate(picks))
    if idx.size > max_points:
        idx = idx[np.linspace(0, idx.size - 1, max_points).round().astype(np.int64)]
    return TopicWindow(t_s[idx], {k: v[idx] for k, v in floats.items()}, total, method)


def _indices(fn, t: np.ndarray, y: np.ndarray, n: int) -> np.ndarray:
    """Indices picked by a decimator: it returns either indices or (t, y) pairs."""
    out = fn(t, y, n)
    if isinstance(out, tuple):
        tt = out[0]
        return np.searchsorted(t, np.asarray(tt))
    return np.asarray(out, dtype=np.int64)


def iter_csv(path: Path, topic: str, *, run_start_ns: int, run_end_ns: int, start_s: float | None = None,
             end_s: float | None = None, block_s: float = 60.0) -> Iterator[str]:
    """Samples of `topic` in [start_s, end_s) as CSV text, one `block_s` window of the
    run at a time (memory bounded by the window, not the run), the header once."""
    lo = 0.0 if start_s is None else start_s
    hi = (run_end_ns - run_start_ns) / 1e9 + 1e-9 if end_s is None else end_s
    rows, a, last = 0, lo, None
    while a < hi:
        b = min(a + block_s, hi)
        last = read_window(path, topic, run_start_ns=run_start_ns, start_s=a, end_s=b)
        if last.count:
            yield last.to_csv(header=rows == 0)
            rows += last.count
        progress.report("export", b - lo, hi - lo, "s")
        a = b
    if rows == 0 and last is not None:
        yield last.to_csv()  # the header of an empty window


def write_csv(path: Path, topic: str, out, **window) -> int:
    """`iter_csv` into the text stream `out`; returns the data rows written."""
    lines = 0
    for text in iter_csv(path, topic, **window):
        out.write(text)
        lines += text.count("\n")
    return max(lines - 1, 0)  # less the header line (none when the window is empty)
