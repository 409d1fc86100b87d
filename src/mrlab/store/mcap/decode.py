"""Decoding gathered Message records into columns: fixed registry layouts for all
records at once with numpy, anything else protobuf one message at a time (the
registry's class, or one built from the file's own schema). A field a message leaves out
(proto3 `optional`) is absent: no column when no record carries it."""

from __future__ import annotations

from typing import Any

import numpy as np

from mrlab.errors import CorruptMcap
from mrlab.schemas import TopicSpec, registry
from mrlab.signals import TopicFrame
from mrlab.store.mcap import records as rec
from mrlab.store.mcap.mcapfile import McapFile
from mrlab.store.mcap.summary import ChannelInfo


def _rows(buf: np.ndarray, offs: np.ndarray, width: int) -> np.ndarray:
    """(n, width) bytes starting at each offset: a strided view when the records are
    evenly spaced (fixed-layout topics interleaved on one time base), else a gather."""
    n = offs.size
    if n > 1 and int(offs[-1]) + width <= buf.size:
        step = int(offs[1] - offs[0])
        if step >= width and offs[-1] - offs[0] == step * (n - 1) and np.all(np.diff(offs) == step):
            return np.lib.stride_tricks.as_strided(buf[int(offs[0]) :], shape=(n, width), strides=(step, 1), writeable=False)
    return buf[offs[:, None] + np.arange(width)]


def _records_to_arrays(parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]], payload_size: int | None):
    """Concatenate gathered records: (t int64, fixed payload (n, L) uint8 or None, list of
    variable payloads or None). Fixed when every record's data is `payload_size` bytes;
    `payload_size=-1`: the size of the first record's data (fixed layouts whose fields
    present vary by file)."""
    if not parts:
        return np.empty(0, dtype=np.int64), (np.empty((0, max(payload_size, 0)), np.uint8) if payload_size is not None else None), None
    if payload_size == -1:
        first = next(((b, o) for _, b, o in parts if o.size), None)
        if first is None:
            return np.empty(0, dtype=np.int64), np.empty((0, 0), np.uint8), None
        first_buf, first_offs = first
        head0 = _rows(first_buf, first_offs[:1], rec.MESSAGE_HEADER)
        payload_size = int(np.ascontiguousarray(head0[:, 1:9]).view("<u8")[0, 0]) - (rec.MESSAGE_HEADER - rec.RECORD_PREFIX)
    fixed_rows: list[np.ndarray] = []
    ts: list[np.ndarray] = []
    var: list[list[bytes] | None] = []  # None: that part's records are in fixed_rows
    fixed_ok = payload_size is not None
    for _t, buf, offs in parts:
        head = _rows(buf, offs, rec.MESSAGE_HEADER)
        lens = np.ascontiguousarray(head[:, 1:9]).view("<u8").ravel()
        ts.append(np.ascontiguousarray(head[:, 15:23]).view("<u8").ravel())
        if fixed_ok and payload_size is not None and np.all(lens == payload_size + rec.MESSAGE_HEADER - rec.RECORD_PREFIX):
            fixed_rows.append(_rows(buf, offs + rec.MESSAGE_HEADER, payload_size))
            var.append(None)
        else:
            fixed_ok = False
            var.append([bytes(buf[o + rec.MESSAGE_HEADER : o + rec.RECORD_PREFIX + int(n)]) for o, n in zip(offs.tolist(), lens.tolist())])
    t_all = np.concatenate(ts).astype(np.int64)
    if fixed_ok:
        return t_all, (np.concatenate(fixed_rows) if len(fixed_rows) > 1 else np.ascontiguousarray(fixed_rows[0])), None
    msgs: list[bytes] = []
    fi = iter(fixed_rows)
    for v in var:
        if v is None:
            msgs.extend(bytes(r) for r in next(fi))
        else:
            msgs.extend(v)
    return t_all, None, msgs


def _as_column(values: list) -> np.ndarray:
    arr = np.asarray(values) if values else np.empty(0, dtype=np.float64)
    if arr.dtype.kind in "fiub" and arr.ndim == 1:
        return arr.astype(np.float64) if arr.dtype.kind == "f" or arr.dtype.itemsize <= 4 else arr
    out = np.empty(len(values), dtype=object)
    out[:] = values
    return out


def _fixed_columns(cols: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {k: (v.astype(np.float64) if v.dtype.kind == "f" or v.dtype.itemsize <= 4 else v) for k, v in cols.items()}


class _Decoders:
    """Message classes per channel: the registry's when the channel carries the registry's
    message, else one built from the file's own protobuf schema."""

    def __init__(self, mf: McapFile) -> None:
        self.mf = mf
        self._cls: dict[int, Any] = {}

    def spec(self, info: ChannelInfo) -> TopicSpec | None:
        spec = registry().topics.get(info.topic)
        if spec is not None and info.message_encoding == "protobuf" and info.schema_name == spec.message:
            return spec
        return None

    def cls(self, info: ChannelInfo):
        if info.id in self._cls:
            return self._cls[info.id]
        spec = self.spec(info)
        if spec is not None:
            cls = registry().message_class(spec.message)
        elif info.message_encoding == "protobuf" and info.schema_encoding == "protobuf":
            from mcap_protobuf.decoder import (
                DecoderFactory,  # deferred: start-up time (issue 19), loads mcap_protobuf only when used
            )

            schema = self.mf.summary.schemas[self.mf._raw_channels[info.id].schema_id]
            decode = DecoderFactory().decoder_for("protobuf", schema)
            if decode is None:
                raise ValueError(f"topic {info.topic!r}: no protobuf decoder for its schema {info.schema_name!r}")
            cls = type(decode(b""))
        else:
            raise ValueError(
                f"topic {info.topic!r} is {info.message_encoding!r} with schema {info.schema_name!r}: not protobuf, "
                "so it has no columns; read it with read_raw_messages"
            )
        self._cls[info.id] = cls
        return cls

    def columns(self, info: ChannelInfo, msgs: list[bytes]) -> dict[str, np.ndarray]:
        cls = self.cls(info)
        try:
            decoded = [cls.FromString(m) for m in msgs]
        except Exception as exc:  # protobuf's DecodeError: name the channel, keep the cause
            raise CorruptMcap(f"topic {info.topic!r}: a message does not decode as {info.schema_name}: {exc}", file=self.mf.path.name) from exc
        out = {}
        for fd in cls.DESCRIPTOR.fields:
            if _repeated(fd):
                out[fd.name] = _as_column([list(getattr(m, fd.name)) for m in decoded])
            elif _optional_scalar(fd):
                # explicit presence: absent in every message -> no column; in some -> NaN there
                has = [m.HasField(fd.name) for m in decoded]
                if decoded and not any(has):
                    continue
                col = _as_column([getattr(m, fd.name) for m in decoded])
                if not all(has) and col.dtype.kind == "f":
                    col[~np.asarray(has)] = np.nan
                out[fd.name] = col
            else:
                out[fd.name] = _as_column([getattr(m, fd.name) for m in decoded])
        return out


def _optional_scalar(fd) -> bool:
    """A proto3 `optional` scalar (explicit presence, not a message field)."""
    return fd.message_type is None and bool(getattr(fd, "has_presence", False)) and fd.containing_oneof is not None


def _repeated(fd) -> bool:
    return bool(fd.is_repeated) if hasattr(fd, "is_repeated") else fd.label == fd.LABEL_REPEATED


def _decode_part(dec: _Decoders, info: ChannelInfo, parts: list) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(t, columns) of one channel's gathered records, all decided together: a fixed
    layout (of the first record's fields) when every record has it, else protobuf."""
    spec = dec.spec(info)
    size = -1 if spec is not None and spec.fixed else None
    t, payload, msgs = _records_to_arrays(parts, size)
    cols = spec.decode_fixed(payload) if payload is not None and spec is not None else None
    if cols is not None:
        cols = _fixed_columns(cols)
    else:
        if msgs is None:
            msgs = [bytes(r) for r in payload] if payload is not None else []
        cols = dec.columns(info, msgs)
    return t, cols


def _join(pieces: list[tuple[np.ndarray, dict[str, np.ndarray]]]) -> TopicFrame:
    """One TopicFrame from (t, columns) pieces (a topic's channels). Each column's pieces
    are released as soon as it is joined, so the peak is the frame plus one column."""
    t = np.concatenate([p[0] for p in pieces]) if len(pieces) > 1 else pieces[0][0]
    names = [k for k in pieces[0][1] if all(k in p[1] for p in pieces)]
    cols = {}
    for k in names:
        cols[k] = np.concatenate([p[1].pop(k) for p in pieces]) if len(pieces) > 1 else pieces[0][1].pop(k)
    if t.size > 1 and np.any(t[1:] < t[:-1]):
        order = np.argsort(t, kind="stable")
        t = t[order]
        cols = {k: v[order] for k, v in cols.items()}
    return TopicFrame(t, cols)


class _Sink:
    """One channel's columns, filled chunk by chunk. When the whole file is read the
    channel's message count (its statistics) is known and the chunks are copied into
    arrays of that length as they come (the peak is the columns); otherwise they are kept
    and joined after. `mixed` when chunks decode to different fields or types (a layout
    whose fields present change within the channel): the caller then decodes the channel
    in one piece, as if gathered whole."""

    def __init__(self, expect: int) -> None:
        self.expect = expect
        self.n = 0
        self.t: np.ndarray | None = None
        self.cols: dict[str, np.ndarray] = {}
        self.pieces: list[tuple[np.ndarray, dict[str, np.ndarray]]] = []
        self.kinds: dict[str, np.dtype] | None = None
        self.mixed = False

    def add(self, t: np.ndarray, cols: dict[str, np.ndarray]) -> None:
        kinds = {k: v.dtype for k, v in cols.items()}
        if self.kinds is None:
            self.kinds = kinds
        elif kinds != self.kinds or any(v.ndim != 1 for v in cols.values()):
            self.mixed = True
        if self.mixed:
            self.t, self.cols, self.pieces = None, {}, []
            return
        if self.t is None and not self.pieces and self.expect > 0:
            self.t = np.empty(self.expect, dtype=np.int64)
            self.cols = {k: np.empty(self.expect, dtype=v.dtype) for k, v in cols.items()}
        if self.t is None or self.n + t.size > self.expect:
            self._spill()
            self.pieces.append((t, cols))
            return
        end = self.n + t.size
        self.t[self.n : end] = t
        for k, v in cols.items():
            self.cols[k][self.n : end] = v
        self.n = end

    def _spill(self) -> None:
        if self.t is not None:
            self.pieces.append((self.t[: self.n], {k: v[: self.n] for k, v in self.cols.items()}))
            self.t, self.cols = None, {}

    def out(self) -> list[tuple[np.ndarray, dict[str, np.ndarray]]]:
        self._spill()
        return self.pieces


def _frames(mf: McapFile, dec: _Decoders, infos: dict[str, list[ChannelInfo]], start_ns, end_ns) -> dict[str, TopicFrame]:
    """Frames of several topics in one pass over the chunks: each chunk is decompressed
    once, decoded at once into columns and dropped, so memory is bounded by the columns
    read (not the decompressed records of the whole window)."""
    owner = {i.id: i for v in infos.values() for i in v}
    whole = start_ns is None and end_ns is None
    sinks = {cid: _Sink(i.message_count if whole else 0) for cid, i in owner.items()}
    for cid, part in mf.iter_gather(list(owner), start_ns, end_ns):
        if not sinks[cid].mixed:
            sinks[cid].add(*_decode_part(dec, owner[cid], [part]))
    out = {}
    for topic, chans in infos.items():
        parts = []
        for i in chans:
            sink = sinks.pop(i.id)
            if sink.mixed:  # rare: decode the channel from all its records at once
                parts.append(_decode_part(dec, i, mf.gather([i.id], start_ns, end_ns)[i.id]))
            else:
                parts += sink.out() or [_decode_part(dec, i, [])]
        out[topic] = _join(parts)
    return out


def _topic_frame(mf: McapFile, dec: _Decoders, topic: str, start_ns, end_ns) -> TopicFrame:
    infos = mf.summary.channels_on(topic)
    if not infos:
        mf.summary.channel(topic)  # raises NotFound naming the topics
    return _frames(mf, dec, {topic: infos}, start_ns, end_ns)[topic]
