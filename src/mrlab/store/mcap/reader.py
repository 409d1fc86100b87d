"""Reading run MCAP files through their indexes: the summary (channels, counts, times,
metadata, attachments) and windowed topic reads that touch only the chunks overlapping
[start_ns, end_ns), locate one channel's records by the chunk's message index and decode
fixed layouts for all of them at once with numpy.

Files without chunk or message indexes are read with a plain `mcap` scan; files without
a summary can still be read (`read_topic`...) but `read_summary` rejects them.
"""

from __future__ import annotations

import os
import struct
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, Iterable, Iterator

import numpy as np
from mcap.opcode import Opcode
from mcap.records import ChunkIndex, Schema, Statistics

from mrlab.errors import CorruptMcap, NotFound
from mrlab.schemas import TopicSpec, registry
from mrlab.signals import RunSignals, TopicFrame
from mrlab.store.mcap import records as rec
from mrlab.store.mcap.scan import ScanError, Scanner, decompress

EVENT_TOPICS = ("/events", "/validation/verdicts")
_CACHE_CHUNKS = 8
_CACHE_SUMMARIES = 32
_SUMMARIES: OrderedDict = OrderedDict()


@dataclass(frozen=True)
class ChannelInfo:
    """One channel as the summary describes it; times are log times in ns (None if the
    channel has no messages)."""

    id: int
    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    metadata: dict[str, str]
    message_count: int
    start_ns: int | None
    end_ns: int | None


@dataclass(frozen=True)
class AttachmentInfo:
    name: str
    media_type: str
    log_time_ns: int
    create_time_ns: int
    size: int
    offset: int


@dataclass
class McapSummary:
    """What a file holds, from its summary section (no message data read)."""

    profile: str
    library: str
    channels: dict[int, ChannelInfo]
    schemas: dict[int, Schema]
    metadata: list[tuple[str, dict[str, str]]]
    attachments: list[AttachmentInfo]
    statistics: Statistics | None
    chunk_indexes: list[ChunkIndex] = field(repr=False, default_factory=list)
    has_summary: bool = True

    @property
    def topics(self) -> list[str]:
        return sorted({c.topic for c in self.channels.values()})

    def channels_on(self, topic: str) -> list[ChannelInfo]:
        return [c for c in self.channels.values() if c.topic == topic]

    def channel(self, topic: str) -> ChannelInfo:
        """The channel of `topic` (the first, if a foreign file has several); NotFound if none."""
        hits = self.channels_on(topic)
        if not hits:
            raise NotFound(f"topic {topic!r} is not in this file; topics: {', '.join(self.topics) or 'none'}")
        return hits[0]

    @property
    def message_count(self) -> int:
        return sum(c.message_count for c in self.channels.values())

    @property
    def start_ns(self) -> int | None:
        starts = [c.start_ns for c in self.channels.values() if c.start_ns is not None]
        return min(starts) if starts else None

    @property
    def end_ns(self) -> int | None:
        ends = [c.end_ns for c in self.channels.values() if c.end_ns is not None]
        return max(ends) if ends else None

    @property
    def metadata_dict(self) -> dict[str, str]:
        """All metadata records merged (a later record's key wins)."""
        out: dict[str, str] = {}
        for _, values in self.metadata:
            out.update(values)
        return out

    @property
    def indexed(self) -> bool:
        """True when every chunk has message indexes (windowed reads need no scan)."""
        return self.has_summary and all(ci.message_index_offsets for ci in self.chunk_indexes) and (
            bool(self.chunk_indexes) or self.message_count == 0
        )


def _window(start_ns: int | None, end_ns: int | None) -> tuple[int, int]:
    lo = 0 if start_ns is None else int(start_ns)
    hi = (1 << 64) - 1 if end_ns is None else int(end_ns)
    if start_ns is not None and end_ns is not None and hi < lo:
        raise ValueError(f"end_ns ({end_ns}) is before start_ns ({start_ns})")
    return lo, hi


class McapFile:
    """An open MCAP file with its summary; reads channels over time windows.

    `require_summary=False` accepts files without a summary section (the summary is then
    built by a scan). `channel_times=False` skips the per-channel first/last times (a few
    message-index reads) when only messages are wanted. Parsed summaries are cached per
    (path, size, mtime): run files do not change once written."""

    def __init__(self, path: str | os.PathLike, *, require_summary: bool = True, channel_times: bool = True) -> None:
        self.path = Path(path)
        self.f: BinaryIO = open(self.path, "rb")
        st = os.fstat(self.f.fileno())
        self.size = st.st_size
        self._chunks: OrderedDict[int, bytes] = OrderedDict()
        self._channel_times = channel_times
        key = (str(self.path.resolve()), st.st_size, st.st_mtime_ns, channel_times)
        hit = _SUMMARIES.get(key)
        if hit is not None:
            _SUMMARIES.move_to_end(key)
            self.summary, self._raw_channels, self._schemas, self._stats, self._chunk_list = hit
            return
        try:
            self.summary = self._read_summary()
        except CorruptMcap as exc:
            if require_summary or "no summary" not in exc.reason:
                self.f.close()
                raise
            self.summary = self._scan_summary()
            self._stats = None
        _SUMMARIES[key] = (self.summary, self._raw_channels, self._schemas, self._stats, self._chunk_list)
        if len(_SUMMARIES) > _CACHE_SUMMARIES:
            _SUMMARIES.popitem(last=False)

    def time_range(self) -> tuple[int, int] | None:
        """(first, last) log time of any message, from statistics or chunk indexes."""
        st = self._stats
        if st is not None and st.message_count:
            return st.message_start_time, st.message_end_time
        if self._chunk_list:
            return min(c.message_start_time for c in self._chunk_list), max(c.message_end_time for c in self._chunk_list)
        lo, hi = self.summary.start_ns, self.summary.end_ns
        return None if lo is None else (lo, hi)

    def close(self) -> None:
        self.f.close()

    def __enter__(self) -> "McapFile":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _corrupt(self, reason: str) -> CorruptMcap:
        return CorruptMcap(reason, file=self.path.name)

    def _pread(self, offset: int, n: int) -> bytes:
        self.f.seek(offset)
        data = self.f.read(n)
        if len(data) != n:
            raise self._corrupt(f"truncated: needed {n} bytes at byte {offset}, file has {self.size}")
        return data

    # ------------------------------------------------------------------ summary

    def _read_summary(self) -> McapSummary:
        start = self._pread(0, min(8, self.size))
        if start != rec.MAGIC:
            raise self._corrupt(f"bad magic: file starts with {start!r}, not an MCAP file")
        if self.size < 2 * len(rec.MAGIC) + rec.FOOTER_RECORD:
            raise self._corrupt(f"truncated: {self.size} bytes is too short to hold a footer (no summary)")
        head = self._header()
        if self._pread(self.size - 8, 8) != rec.MAGIC:
            raise self._corrupt("truncated or not closed: no end magic, so no footer and no summary")
        footer_at = self.size - 8 - rec.FOOTER_RECORD
        raw_footer = self._pread(footer_at, rec.FOOTER_RECORD)
        if raw_footer[0] != Opcode.FOOTER:
            raise self._corrupt(f"no Footer record before the end magic (byte {footer_at})")
        footer = rec.parse(Opcode.FOOTER, raw_footer[rec.RECORD_PREFIX :])
        if footer.summary_start == 0:
            raise self._corrupt("no summary section (footer summary_start is 0)")
        if not 8 <= footer.summary_start <= footer_at:
            raise self._corrupt(f"footer summary_start {footer.summary_start} is outside the file")
        blob = self._pread(footer.summary_start, footer_at - footer.summary_start)
        if footer.summary_crc != 0:
            import zlib

            got = zlib.crc32(raw_footer[:-4], zlib.crc32(blob))
            if got != footer.summary_crc:
                raise self._corrupt(f"summary CRC mismatch: footer says {footer.summary_crc}, bytes give {got}")
        schemas: dict[int, Schema] = {}
        channels = {}
        stats = None
        chunk_indexes: list[ChunkIndex] = []
        attachments: list[AttachmentInfo] = []
        metadata_at: list[tuple[int, int]] = []
        try:
            for _, opcode, body in rec.walk(blob, footer.summary_start):
                obj = rec.parse(opcode, body)
                if opcode == Opcode.SCHEMA:
                    schemas[obj.id] = obj
                elif opcode == Opcode.CHANNEL:
                    channels[obj.id] = obj
                elif opcode == Opcode.STATISTICS:
                    stats = obj
                elif opcode == Opcode.CHUNK_INDEX:
                    chunk_indexes.append(obj)
                elif opcode == Opcode.ATTACHMENT_INDEX:
                    attachments.append(AttachmentInfo(obj.name, obj.media_type, obj.log_time, obj.create_time, obj.data_size, obj.offset))
                elif opcode == Opcode.METADATA_INDEX:
                    metadata_at.append((obj.offset, obj.length))
        except rec.RecordError as exc:
            raise self._corrupt(f"bad summary record: {exc}") from None
        metadata = []
        for off, length in metadata_at:
            raw = self._pread(off, length)
            if raw[0] != Opcode.METADATA:
                raise self._corrupt(f"metadata index points at byte {off}, which is not a Metadata record")
            try:
                m = rec.parse(Opcode.METADATA, raw[rec.RECORD_PREFIX :])
            except rec.RecordError as exc:
                raise self._corrupt(f"bad Metadata record at byte {off}: {exc}") from None
            metadata.append((m.name, m.metadata))
        chunk_indexes.sort(key=lambda ci: (ci.message_start_time, ci.chunk_start_offset))
        self._raw_channels, self._schemas, self._stats = channels, schemas, stats
        self._chunk_list = chunk_indexes
        if not self._channel_times:
            counts = dict(stats.channel_message_counts) if stats is not None else {}
            bounds = {}
        elif chunk_indexes and all(ci.message_index_offsets for ci in chunk_indexes):
            counts, bounds = self._indexed_counts(channels)
        else:  # no message indexes: counts from statistics, times from a scan
            counts, bounds = self._scanned_counts()
        infos = {cid: self._info(ch, counts.get(cid, 0), bounds.get(cid)) for cid, ch in channels.items()}
        return McapSummary(head.profile, head.library, infos, schemas, metadata, attachments, stats, chunk_indexes)

    def _header(self):
        prefix = self._pread(8, rec.RECORD_PREFIX)
        opcode, length = struct.unpack("<BQ", prefix)
        if opcode != Opcode.HEADER or length > self.size:
            raise self._corrupt(f"no Header record at byte 8 (found {rec.opcode_name(opcode)})")
        try:
            return rec.parse(Opcode.HEADER, self._pread(8 + rec.RECORD_PREFIX, length))
        except rec.RecordError as exc:
            raise self._corrupt(f"bad Header record: {exc}") from None

    def _info(self, ch, count: int, bounds: tuple[int, int] | None) -> ChannelInfo:
        schema = self._schemas.get(ch.schema_id)
        return ChannelInfo(
            id=ch.id,
            topic=ch.topic,
            message_encoding=ch.message_encoding,
            schema_name=schema.name if schema else "",
            schema_encoding=schema.encoding if schema else "",
            metadata=dict(ch.metadata),
            message_count=count,
            start_ns=bounds[0] if bounds else None,
            end_ns=bounds[1] if bounds else None,
        )

    def _indexed_counts(self, channels) -> tuple[dict[int, int], dict[int, tuple[int, int]]]:
        """Counts from message index lengths (no chunk is decompressed); exact first and
        last times from the message indexes of the few chunks that can hold them."""
        stats = self._stats
        if stats is not None and stats.channel_message_counts and set(stats.channel_message_counts) >= set(channels):
            counts = dict(stats.channel_message_counts)
        else:
            counts = {}
            for ci in self._chunk_list:
                for cid, n in self._index_lengths(ci).items():
                    counts[cid] = counts.get(cid, 0) + n
        bounds: dict[int, tuple[int, int]] = {}
        for cid in channels:
            have = [ci for ci in self._chunk_list if cid in ci.message_index_offsets]
            lo = hi = None
            for ci in sorted(have, key=lambda c: c.message_start_time):
                if lo is not None and ci.message_start_time >= lo:
                    break
                t = self.message_index(ci, cid)[:, 0]
                if t.size:
                    lo = int(t.min()) if lo is None else min(lo, int(t.min()))
            for ci in sorted(have, key=lambda c: c.message_end_time, reverse=True):
                if hi is not None and ci.message_end_time <= hi:
                    break
                t = self.message_index(ci, cid)[:, 0]
                if t.size:
                    hi = int(t.max()) if hi is None else max(hi, int(t.max()))
            if lo is not None:
                bounds[cid] = (lo, hi)
        return counts, bounds

    def _index_lengths(self, ci: ChunkIndex) -> dict[int, int]:
        out = {}
        for cid, off in ci.message_index_offsets.items():
            raw = self._pread(off, rec.RECORD_PREFIX + 6)
            if raw[0] != Opcode.MESSAGE_INDEX:
                raise self._corrupt(f"chunk index points at byte {off} for channel {cid}: not a MessageIndex record")
            out[cid] = struct.unpack_from("<I", raw, rec.RECORD_PREFIX + 2)[0] // 16
        return out

    def _scanned_counts(self) -> tuple[dict[int, int], dict[int, tuple[int, int]]]:
        counts: dict[int, int] = {}
        bounds: dict[int, tuple[int, int]] = {}
        for cid, t, _ in self._scan_messages(None, 0, (1 << 64) - 1):
            counts[cid] = counts.get(cid, 0) + 1
            lo, hi = bounds.get(cid, (t, t))
            bounds[cid] = (min(lo, t), max(hi, t))
        return counts, bounds

    def _scan_summary(self) -> McapSummary:
        """A summary built by reading the whole file (for files written without one)."""
        self._raw_channels, self._schemas, self._chunk_list = {}, {}, []
        metadata, attachments, header = [], [], None
        try:
            scanner = Scanner(self.f, self.size, validate_crcs=False)
            for at, opcode, obj in scanner:
                if opcode == Opcode.HEADER:
                    header = obj
                elif opcode == Opcode.SCHEMA:
                    self._schemas[obj.id] = obj
                elif opcode == Opcode.CHANNEL:
                    self._raw_channels[obj.id] = obj
                elif opcode == Opcode.METADATA:
                    metadata.append((obj.name, obj.metadata))
                elif opcode == Opcode.ATTACHMENT:
                    attachments.append(AttachmentInfo(obj.name, obj.media_type, obj.log_time, obj.create_time, obj.size, obj.offset))
                elif opcode == Opcode.CHUNK:
                    buf, offs, ops = scanner.open_chunk(obj, at)
                    for off in offs[ops == Opcode.SCHEMA].tolist() + offs[ops == Opcode.CHANNEL].tolist():
                        inner = rec.parse(buf[off], memoryview(buf)[off + 9 : off + 9 + struct.unpack_from("<Q", buf, off + 1)[0]])
                        (self._schemas if buf[off] == Opcode.SCHEMA else self._raw_channels)[inner.id] = inner
        except ScanError as exc:
            if not exc.reason.startswith("truncated"):
                raise self._corrupt(exc.reason) from None
            # an unfinished file (a live session still writing, or killed): use what is whole
        counts, bounds = self._scanned_counts()
        infos = {cid: self._info(ch, counts.get(cid, 0), bounds.get(cid)) for cid, ch in self._raw_channels.items()}
        return McapSummary(header.profile if header else "", header.library if header else "", infos, self._schemas, metadata, attachments, None, [], has_summary=False)

    # ------------------------------------------------------------------ chunks and messages

    def message_index(self, ci: ChunkIndex, cid: int) -> np.ndarray:
        """(n, 2) uint64 (log_time, offset) of one channel in one chunk."""
        off = ci.message_index_offsets.get(cid)
        if off is None:
            return np.empty((0, 2), dtype=np.uint64)
        prefix = self._pread(off, rec.RECORD_PREFIX)
        opcode, length = struct.unpack("<BQ", prefix)
        if opcode != Opcode.MESSAGE_INDEX or length > self.size - off:
            raise self._corrupt(f"chunk index points at byte {off} for channel {cid}: not a MessageIndex record")
        try:
            mi = rec.parse(opcode, self._pread(off + rec.RECORD_PREFIX, length))
        except rec.RecordError as exc:
            raise self._corrupt(f"bad MessageIndex at byte {off}: {exc}") from None
        return mi.records

    def chunk_records(self, ci: ChunkIndex) -> bytes:
        """The decompressed records of a chunk (a few are cached for neighbouring reads)."""
        hit = self._chunks.get(ci.chunk_start_offset)
        if hit is not None:
            self._chunks.move_to_end(ci.chunk_start_offset)
            return hit
        raw = self._pread(ci.chunk_start_offset, ci.chunk_length)
        try:
            chunk = rec.parse(Opcode.CHUNK, memoryview(raw)[rec.RECORD_PREFIX :])
            data = decompress(chunk.compression, chunk.data, chunk.uncompressed_size)
        except (rec.RecordError, ValueError) as exc:
            raise self._corrupt(f"bad Chunk at byte {ci.chunk_start_offset}: {exc}") from None
        self._chunks[ci.chunk_start_offset] = data
        if len(self._chunks) > _CACHE_CHUNKS:
            self._chunks.popitem(last=False)
        return data

    def gather(self, channel_ids: Iterable[int], start_ns: int | None = None, end_ns: int | None = None) -> dict[int, list[tuple[np.ndarray, np.ndarray, np.ndarray]]]:
        """Per channel, per chunk touched: (log_time u64, records buffer u8, offsets i64)
        of the messages in [start_ns, end_ns), located by message index; only chunks that
        overlap the window and hold one of the channels are decompressed."""
        want = list(channel_ids)
        out: dict[int, list] = {cid: [] for cid in want}
        for cid, part in self.iter_gather(want, start_ns, end_ns):
            out[cid].append(part)
        return out

    def iter_gather(self, channel_ids: Iterable[int], start_ns: int | None = None, end_ns: int | None = None) -> Iterator[tuple[int, tuple[np.ndarray, np.ndarray, np.ndarray]]]:
        """`gather`, one chunk at a time: (channel id, (log_time, buffer, offsets))."""
        lo, hi = _window(start_ns, end_ns)
        want = list(channel_ids)
        if not self.summary.indexed:
            for cid, t, data in self._scan_messages(set(want), lo, hi):
                arr = np.frombuffer(data, dtype=np.uint8)
                yield cid, (np.asarray([t], dtype=np.uint64), arr, np.zeros(1, dtype=np.int64))
            return
        for ci in self.summary.chunk_indexes:
            if ci.message_end_time < lo or ci.message_start_time >= hi:
                continue
            hits = {}
            for cid in want:
                if cid not in ci.message_index_offsets:
                    continue
                entries = self.message_index(ci, cid)
                keep = (entries[:, 0] >= lo) & (entries[:, 0] < hi)
                if keep.any():
                    hits[cid] = entries[keep]
            if not hits:
                continue
            buf = np.frombuffer(self.chunk_records(ci), dtype=np.uint8)
            for cid, entries in hits.items():
                offs = entries[:, 1].astype(np.int64)
                if offs.size and int(offs.max()) + rec.MESSAGE_HEADER > buf.size:
                    raise self._corrupt(f"message index of channel {cid} points past chunk at byte {ci.chunk_start_offset}")
                yield cid, (entries[:, 0], buf, offs)

    def _scan_messages(self, channel_ids: set[int] | None, lo: int, hi: int) -> Iterator[tuple[int, int, bytes]]:
        """(channel id, log time, whole Message record) by a sequential scan, file order."""
        scanner = Scanner(self.f, self.size, validate_crcs=False)
        try:
            for at, opcode, obj in scanner:
                if opcode == Opcode.MESSAGE:
                    found = [(obj.channel_id, obj.log_time, rec.message(obj.channel_id, obj.sequence, obj.log_time, obj.publish_time, obj.data))]
                elif opcode == Opcode.CHUNK:
                    buf, offs, ops = scanner.open_chunk(obj, at)
                    found = []
                    for off in offs[ops == Opcode.MESSAGE].tolist():
                        n = struct.unpack_from("<Q", buf, off + 1)[0]
                        cid, t = struct.unpack_from("<H", buf, off + 9)[0], struct.unpack_from("<Q", buf, off + 15)[0]
                        found.append((cid, t, buf[off : off + 9 + n]))
                else:
                    continue
                for cid, t, data in found:
                    if (channel_ids is None or cid in channel_ids) and lo <= t < hi:
                        yield cid, t, data
        except ScanError as exc:
            if exc.reason.startswith("truncated"):
                return  # an unfinished file (live or killed writer): the whole records are readable
            raise self._corrupt(exc.reason) from None


# ---------------------------------------------------------------------------- decoding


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
    variable payloads or None). Fixed when every record's data is `payload_size` bytes."""
    if not parts:
        return np.empty(0, dtype=np.int64), (np.empty((0, payload_size), np.uint8) if payload_size else None), None
    fixed_rows, ts, var = [], [], []
    fixed_ok = payload_size is not None
    for t, buf, offs in parts:
        head = _rows(buf, offs, rec.MESSAGE_HEADER)
        lens = np.ascontiguousarray(head[:, 1:9]).view("<u8").ravel()
        ts.append(np.ascontiguousarray(head[:, 15:23]).view("<u8").ravel())
        if fixed_ok and np.all(lens == payload_size + rec.MESSAGE_HEADER - rec.RECORD_PREFIX):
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
            from mcap_protobuf.decoder import DecoderFactory

            schema = self.mf.summary.schemas[self.mf._raw_channels[info.id].schema_id]
            decode = DecoderFactory().decoder_for("protobuf", schema)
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
            out[fd.name] = _as_column([getattr(m, fd.name) if not _repeated(fd) else list(getattr(m, fd.name)) for m in decoded])
        return out


def _repeated(fd) -> bool:
    return bool(fd.is_repeated) if hasattr(fd, "is_repeated") else fd.label == fd.LABEL_REPEATED


def _frame(mf: McapFile, dec: _Decoders, infos: list[ChannelInfo], gathered: dict[int, list]) -> TopicFrame:
    """One TopicFrame from the gathered records of a topic's channel(s), in log-time order."""
    ts, colsets = [], []
    for info in infos:
        spec = dec.spec(info)
        size = spec.record_size if spec is not None and spec.fixed else None
        t, payload, msgs = _records_to_arrays(gathered.get(info.id, []), size)
        cols = spec.decode_fixed(payload) if payload is not None else None
        if cols is not None:
            cols = _fixed_columns(cols)
        else:
            if msgs is None:
                msgs = [bytes(r) for r in payload] if payload is not None else []
            cols = dec.columns(info, msgs)
        ts.append(t)
        colsets.append(cols)
    t = np.concatenate(ts) if len(ts) > 1 else ts[0]
    names = list(colsets[0])
    cols = {k: (np.concatenate([c[k] for c in colsets]) if len(colsets) > 1 else colsets[0][k]) for k in names if all(k in c for c in colsets)}
    if t.size > 1 and np.any(t[1:] < t[:-1]):
        order = np.argsort(t, kind="stable")
        t = t[order]
        cols = {k: v[order] for k, v in cols.items()}
    return TopicFrame(t, cols)


def _topic_frame(mf: McapFile, dec: _Decoders, topic: str, start_ns, end_ns) -> TopicFrame:
    infos = mf.summary.channels_on(topic)
    if not infos:
        mf.summary.channel(topic)  # raises NotFound naming the topics
    return _frame(mf, dec, infos, mf.gather([i.id for i in infos], start_ns, end_ns))


# ---------------------------------------------------------------------------- public API


def read_summary(path: str | os.PathLike) -> McapSummary:
    """The file's summary: channels (topic, schema, encoding, count, first/last log time),
    metadata records, attachments, statistics. CorruptMcap if it has no valid summary."""
    with McapFile(path) as mf:
        return mf.summary


def read_topic(path: str | os.PathLike, topic: str, start_ns: int | None = None, end_ns: int | None = None) -> TopicFrame:
    """Samples of one topic in the half-open window [start_ns, end_ns) of log time.

    Fixed-layout registry messages decode with numpy; other protobuf messages (rig files'
    own layouts, events) one by one into columns (numbers as float64, strings as objects).
    NotFound if the topic is not in the file."""
    with McapFile(path, require_summary=False, channel_times=False) as mf:
        return _topic_frame(mf, _Decoders(mf), topic, start_ns, end_ns)


def _events(mf: McapFile, dec: _Decoders, start_ns, end_ns) -> list[dict]:
    from google.protobuf.json_format import MessageToDict

    events = []
    for topic in EVENT_TOPICS:
        for info in mf.summary.channels_on(topic):
            cls = dec.cls(info)
            t, payload, msgs = _records_to_arrays(mf.gather([info.id], start_ns, end_ns)[info.id], None)
            for ti, m in zip(t.tolist(), msgs or []):
                d = MessageToDict(cls.FromString(m), preserving_proto_field_name=True, always_print_fields_with_no_presence=True)
                d["topic"] = topic
                d["t_ns"] = ti
                events.append(d)
    events.sort(key=lambda e: e["t_ns"])
    return events


def _sample_topics(mf: McapFile, dec: _Decoders, topics: Iterable[str] | None) -> list[str]:
    if topics is None:
        return [t for t in mf.summary.topics if t not in EVENT_TOPICS and any(dec.spec(i) is not None and dec.spec(i).fixed for i in mf.summary.channels_on(t))]
    topics = list(topics)
    for t in topics:
        mf.summary.channel(t)
    return topics


def read_run(path: str | os.PathLike, topics: Iterable[str] | None = None, start_ns: int | None = None, end_ns: int | None = None) -> RunSignals:
    """A run's sample topics (default: every fixed-layout registry topic in the file),
    events from /events and /validation/verdicts as dicts (with `topic` and `t_ns`), and
    the merged metadata; `t0_ns` from the `clock_epoch_ns` metadata key (else 0)."""
    with McapFile(path, require_summary=False, channel_times=False) as mf:
        dec = _Decoders(mf)
        return _run_block(mf, dec, _sample_topics(mf, dec, topics), start_ns, end_ns)


def _run_block(mf: McapFile, dec: _Decoders, topics: list[str], start_ns, end_ns) -> RunSignals:
    infos = {t: mf.summary.channels_on(t) for t in topics}
    gathered = mf.gather([i.id for v in infos.values() for i in v], start_ns, end_ns)
    frames = {t: _frame(mf, dec, v, gathered) for t, v in infos.items()}
    meta = mf.summary.metadata_dict
    try:
        t0 = int(meta.get("clock_epoch_ns", 0))
    except ValueError:
        raise CorruptMcap(f"metadata clock_epoch_ns is not an integer: {meta['clock_epoch_ns']!r}", file=mf.path.name) from None
    return RunSignals(topics=frames, t0_ns=t0, events=_events(mf, dec, start_ns, end_ns), metadata=meta)


def iter_blocks(
    path: str | os.PathLike,
    topics: Iterable[str] | None = None,
    start_ns: int | None = None,
    end_ns: int | None = None,
    *,
    block_ns: int = 10_000_000_000,
) -> Iterator[RunSignals]:
    """The run in consecutive windows of `block_ns` (default 10 s) of log time, each a
    `RunSignals` over [a, a + block_ns): memory stays bounded by the block, whatever the
    run's length. Empty windows are skipped."""
    if block_ns <= 0:
        raise ValueError(f"block_ns must be positive, got {block_ns}")
    with McapFile(path, require_summary=False, channel_times=False) as mf:
        dec = _Decoders(mf)
        names = _sample_topics(mf, dec, topics)
        span = mf.time_range()
        if span is None:
            return
        first, last = span
        lo = max(first, start_ns or 0)
        hi = last + 1 if end_ns is None else min(last + 1, int(end_ns))
        a = lo
        while a < hi:
            b = min(a + block_ns, hi)
            block = _run_block(mf, dec, names, a, b)
            if any(len(f) for f in block.topics.values()) or block.events:
                yield block
            a = b


def read_raw_messages(path: str | os.PathLike, topic: str, start_ns: int | None = None, end_ns: int | None = None) -> Iterator[tuple[int, bytes]]:
    """(log_time_ns, data) of every message on `topic` in [start_ns, end_ns), any
    encoding (passthrough channels). Streams one chunk at a time; log-time order within
    each chunk, and overall for files whose chunks do not overlap in time (run files)."""
    with McapFile(path, require_summary=False, channel_times=False) as mf:
        ids = [i.id for i in mf.summary.channels_on(topic)]
        if not ids:
            mf.summary.channel(topic)
        for _, part in mf.iter_gather(ids, start_ns, end_ns):
            t, _, msgs = _records_to_arrays([part], None)
            for i in np.argsort(t, kind="stable").tolist():
                yield int(t[i]), msgs[i]
