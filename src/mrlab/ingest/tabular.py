"""Tabular blocks to SI topic frames, checked as they stream: time monotonic and unique,
no NaN, units converted once per column. Errors name file, row and column."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from mrlab.errors import BadUpload
from mrlab.ingest.columns import ColumnMap
from mrlab.ingest.sources import TabularSource
from mrlab.signals import TopicFrame

INT64_NULL = np.iinfo(np.int64).min
ABSOLUTE_EPOCH_S = 1e9  # t values beyond this (2001-09-09) are taken as Unix time


@dataclass
class TimeBase:
    """How source times become Unix ns. Relative times (the usual `t_s` from 0) are offset
    by the clock epoch (given, else the default, e.g. upload time); times that already look
    like Unix time (beyond 2001) are kept as they are. Decided on the first block."""

    epoch_ns: int | None
    default_epoch_ns: int
    t0_ns: int | None = None
    absolute: bool = False


def iter_frames(
    source: TabularSource,
    maps: list[ColumnMap],
    *,
    file: str,
    timebase: TimeBase,
) -> Iterator[dict[str, TopicFrame]]:
    """Blocks of {topic: TopicFrame} in file order, every sample checked."""
    tmap = next(m for m in maps if m.signal == "time")
    types = block_types(maps)
    prev_t: int | None = None
    for block in source.blocks(types):
        n = len(block)
        if n == 0:
            continue
        raw_t = block.columns[tmap.source]
        t_ns = _time_ns(raw_t, tmap, block.first_row, file, timebase)
        _check_monotonic(t_ns, prev_t, block.first_row, file, tmap.source)
        prev_t = int(t_ns[-1])
        frames: dict[str, TopicFrame] = {}
        for m in maps:
            if m.signal == "time":
                continue
            vals = block.columns[m.source]
            nan = np.isnan(vals)
            if nan.any():
                i = int(np.argmax(nan))
                raise BadUpload("missing value (NaN or empty cell)", file=file, row=block.first_row + i, column=m.source)
            if not np.isfinite(vals).all():
                i = int(np.argmax(~np.isfinite(vals)))
                raise BadUpload("infinite value", file=file, row=block.first_row + i, column=m.source)
            assert m.topic is not None and m.field is not None
            frame = frames.get(m.topic)
            if frame is None:
                frame = frames[m.topic] = TopicFrame(t_ns, {})
            frame.columns[m.field] = vals * m.factor if m.factor != 1.0 else vals
        yield frames
    if prev_t is None:
        raise BadUpload("no data rows", file=file)


def block_types(maps: list[ColumnMap]) -> dict[str, str]:
    """The parse's type of each mapped source column: "i8" for a time in ns, else "f8"."""
    return {m.source: ("i8" if (m.signal == "time" and m.unit.lower() == "ns") else "f8") for m in maps}


def _time_ns(raw: np.ndarray, tmap: ColumnMap, first_row: int, file: str, tb: TimeBase) -> np.ndarray:
    if raw.dtype == np.int64:
        null = raw == INT64_NULL
        if null.any():
            raise BadUpload("missing time value", file=file, row=first_row + int(np.argmax(null)), column=tmap.source)
        rel_ns = raw
        first_s = float(raw[0]) * 1e-9
    else:
        bad = ~np.isfinite(raw)
        if bad.any():
            raise BadUpload("missing or non-finite time value", file=file, row=first_row + int(np.argmax(bad)), column=tmap.source)
        scaled = np.round(raw * (tmap.factor * 1e9))
        over = np.abs(scaled) >= 2.0**63
        if over.any():
            raise BadUpload(_BEYOND_2262, file=file, row=first_row + int(np.argmax(over)), column=tmap.source)
        rel_ns = scaled.astype(np.int64)
        first_s = float(raw[0]) * tmap.factor
    if tb.t0_ns is None:
        tb.absolute = first_s > ABSOLUTE_EPOCH_S
        tb.t0_ns = 0 if tb.absolute else (tb.epoch_ns if tb.epoch_ns is not None else tb.default_epoch_ns)
    late = rel_ns > INT64_MAX - tb.t0_ns
    if late.any():
        raise BadUpload(_BEYOND_2262, file=file, row=first_row + int(np.argmax(late)), column=tmap.source)
    t_ns = rel_ns + tb.t0_ns
    early = t_ns < 0
    if early.any():
        raise BadUpload("time before 1970 once placed at the clock epoch (MCAP log times are unsigned): "
                        "give a later clock_epoch", file=file, row=first_row + int(np.argmax(early)), column=tmap.source)
    return t_ns


INT64_MAX = 2**63 - 1
_BEYOND_2262 = "time beyond the year 2262 (ns since 1970 must fit in 64 bits): check the time column's unit"


def _check_monotonic(t_ns: np.ndarray, prev: int | None, first_row: int, file: str, column: str) -> None:
    full = t_ns if prev is None else np.concatenate(([prev], t_ns))
    d = np.diff(full)
    bad = d <= 0
    if bad.any():
        i = int(np.argmax(bad))
        row = first_row + i + (1 if prev is None else 0)
        what = "duplicate timestamp" if d[i] == 0 else "timestamp goes backwards (time must increase)"
        raise BadUpload(what, file=file, row=row, column=column)
