"""Fast component columns for `send_columns`: Arrow arrays built straight from numpy
with fixed row lengths. The SDK's `Archetype.columns(...)` path partitions row by row
through float lengths (~0.1 s per 600 k rows); these offsets cost nothing."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import rerun as rr

from mrlab.replay import entities as E

MAX_VALUES = 2**31 - 1  # Arrow list offsets are int32


def time_column(t_s) -> rr.TimeColumn:
    """Seconds as whole nanoseconds, rounded (the SDK would truncate 2.098 to 2.097999999)."""
    ns = np.round(np.asarray(t_s, dtype=np.float64) * 1e9).astype(np.int64)
    return rr.TimeColumn(E.TIMELINE, duration=ns.view("timedelta64[ns]"))


def timestamp_column(t_s, t0_ns: int) -> rr.TimeColumn:
    """The same instants as absolute time on the `message_log_time` timeline (t0 + t)."""
    ns = int(t0_ns) + np.round(np.asarray(t_s, dtype=np.float64) * 1e9).astype(np.int64)
    return rr.TimeColumn(E.LOG_TIMELINE, timestamp=ns.view("datetime64[ns]"))


def _offsets(rows: int, per_row: int) -> np.ndarray:
    if rows * per_row > MAX_VALUES:
        raise ValueError(f"{rows} rows x {per_row} values exceed one Arrow column; send in blocks")
    return np.arange(0, rows * per_row + 1, per_row, dtype=np.int32)


def scalars(values: np.ndarray) -> list[rr.ComponentColumn]:
    """(N, k) float64 -> N rows of k scalars (k series of one entity)."""
    v = np.ascontiguousarray(values, dtype=np.float64)
    if v.ndim == 1:
        v = v[:, None]
    if v.ndim != 2:
        raise ValueError(f"values must be (N,) or (N, k), got shape {v.shape}")
    batch = rr.components.ScalarBatch(pa.array(v.ravel(), type=pa.float64()))
    return [rr.ComponentColumn(rr.Scalars.descriptor_scalars(), batch, offsets=_offsets(*v.shape))]


def _vec_values(points: np.ndarray, dim: int) -> pa.FixedSizeListArray:
    flat = pa.array(np.ascontiguousarray(points, dtype=np.float32).reshape(-1), type=pa.float32())
    return pa.FixedSizeListArray.from_arrays(flat, dim)


def points(positions: np.ndarray) -> list[rr.ComponentColumn]:
    """(N, d) with d = 2 or 3 -> N rows of one point each (Points2D / Points3D)."""
    p = np.asarray(positions)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ValueError(f"positions must be (N, 2) or (N, 3), got shape {p.shape}")
    arch, batch_cls = (rr.Points2D, rr.components.Position2DBatch) if p.shape[1] == 2 else (rr.Points3D, rr.components.Position3DBatch)
    batch = batch_cls(_vec_values(p, p.shape[1]).cast(batch_cls._ARROW_DATATYPE))
    return [rr.ComponentColumn(arch.descriptor_positions(), batch, offsets=_offsets(p.shape[0], 1))]


def strips3d(strips: np.ndarray) -> list[rr.ComponentColumn]:
    """(N, k, m, 3) -> N rows of k line strips of m points each (LineStrips3D)."""
    s = np.asarray(strips)
    if s.ndim != 4 or s.shape[3] != 3:
        raise ValueError(f"strips must be (N, k, m, 3), got shape {s.shape}")
    n, k, m, _ = s.shape
    inner = pa.ListArray.from_arrays(pa.array(_offsets(n * k, m)), _vec_values(s, 3))
    batch = rr.components.LineStrip3DBatch(inner.cast(rr.components.LineStrip3DBatch._ARROW_DATATYPE))
    return [rr.ComponentColumn(rr.LineStrips3D.descriptor_strips(), batch, offsets=_offsets(n, k))]
