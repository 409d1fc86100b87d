"""Indexed access to one MCAP file: its summary (validated, cached per file), message
indexes and chunks, and `gather`, which finds a channel's records in a time window while
decompressing only the chunks that overlap it. Files without indexes are scanned.
"""

from __future__ import annotations

import os
import struct
import threading
import zlib
from collections import OrderedDict
from collections.abc import Iterable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import BinaryIO, Protocol, cast

import numpy as np
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, ChunkIndex, Header, Message, Metadata, Schema

from mrlab.errors import CorruptMcap
from mrlab.store.mcap import records as rec
from mrlab.store.mcap.summary import AttachmentInfo, ChannelInfo, McapSummary
from mrlab.store.mcap.walk import AttachmentRef, RecordWalker, WalkError, decompress

_CACHE_CHUNKS = 8
_CACHE_SUMMARIES = 32
_SUMMARIES: OrderedDict = OrderedDict()
_SUMMARIES_LOCK = threading.Lock()  # the API reads files from several threads


class RemoteFile(Protocol):
    """A ranged reader of an object (store.s3range.RangeFile): read like a file, named by
    `identity` (one version of the object) for the summary cache."""

    name: str
    size: int

    @property
    def identity(self) -> tuple[object, ...]: ...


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

    def __init__(self, path: str | os.PathLike[str] | RemoteFile, *, require_summary: bool = True, channel_times: bool = True) -> None:
        if not isinstance(path, (str, os.PathLike)):  # a ranged reader of an object (store.s3range.RangeFile)
            self.path = Path(path.name)
            self.f: BinaryIO = cast(BinaryIO, path)  # read only through seek/read, as a file is
            self.size = path.size
            ident: tuple[object, ...] = (path.identity, self.size)
        else:
            self.path = Path(path)
            self.f = open(self.path, "rb")
            st = os.fstat(self.f.fileno())
            self.size = st.st_size
            ident = (str(self.path.resolve()), st.st_ino, st.st_size, st.st_mtime_ns)
        self._chunks: OrderedDict[int, bytes] = OrderedDict()
        self._channel_times = channel_times
        # cache key: the file's identity plus its last bytes (footer with the summary CRC),
        # so a file rewritten in place within one mtime tick is never mistaken for the old one
        tail = self._pread(max(0, self.size - rec.FOOTER_RECORD - 8), min(self.size, rec.FOOTER_RECORD + 8))
        key = (*ident, tail, channel_times)
        with _SUMMARIES_LOCK:
            hit = _SUMMARIES.get(key)
            if hit is not None:
                _SUMMARIES.move_to_end(key)
        if hit is not None:
            self.summary, self._raw_channels, self._schemas, self._stats, self._chunk_list = hit
            return
        try:
            self.summary = self._read_summary()
        except CorruptMcap as exc:
            if require_summary or "no summary" not in exc.reason:
                self.f.close()
                raise
            self.summary = self._scan_summary()  # an unfinished file: not cached, it grows
            self._stats = None
            return
        with _SUMMARIES_LOCK:
            _SUMMARIES[key] = (self.summary, self._raw_channels, self._schemas, self._stats, self._chunk_list)
            if len(_SUMMARIES) > _CACHE_SUMMARIES:
                _SUMMARIES.popitem(last=False)

    @staticmethod
    def remember(path: str | os.PathLike, summary: McapSummary, channels: dict[int, Channel]) -> None:
        """Cache the summary of a file just written (its writer's, `RunMcapWriter.summary`)
        under the file's identity, so the first readers of a new run do not parse it again."""
        with open(path, "rb") as f:
            st = os.fstat(f.fileno())
            f.seek(max(0, st.st_size - rec.FOOTER_RECORD - 8))
            tail = f.read(min(st.st_size, rec.FOOTER_RECORD + 8))
        ident = (str(Path(path).resolve()), st.st_ino, st.st_size, st.st_mtime_ns)
        stats = summary.statistics
        counts = dict(stats.channel_message_counts) if stats is not None else {}
        bare = replace(summary, channels={cid: replace(c, message_count=counts.get(cid, 0), start_ns=None, end_ns=None)
                                          for cid, c in summary.channels.items()})  # as channel_times=False reads it
        with _SUMMARIES_LOCK:
            for times, summ in ((True, summary), (False, bare)):
                _SUMMARIES[(*ident, tail, times)] = (summ, dict(channels), dict(summary.schemas), stats,
                                                     list(summary.chunk_indexes))
            while len(_SUMMARIES) > _CACHE_SUMMARIES:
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

    def __enter__(self) -> McapFile:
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
        chunk_indexes.sort(key=lambda ci: ci.chunk_start_offset)  # file order: ties keep it
        self._raw_channels, self._schemas, self._stats = channels, schemas, stats
        self._chunk_list = chunk_indexes
        if not self._channel_times:
            counts = dict(stats.channel_message_counts) if stats is not None else {}
            bounds: dict[int, tuple[int, int]] = {}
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
            if lo is not None and hi is not None:  # both or neither: a chunk with a message gives both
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
        metadata: list[tuple[str, dict[str, str]]] = []
        attachments: list[AttachmentInfo] = []
        header: Header | None = None
        try:
            walker = RecordWalker(self.f, self.size, validate_crcs=False)
            for at, _opcode, obj in walker:
                # `rec.parse` gives one `mcap.records` class per opcode (AttachmentRef for attachments)
                if isinstance(obj, Header):
                    header = obj
                elif isinstance(obj, Schema):
                    self._schemas[obj.id] = obj
                elif isinstance(obj, Channel):
                    self._raw_channels[obj.id] = obj
                elif isinstance(obj, Metadata):
                    metadata.append((obj.name, obj.metadata))
                elif isinstance(obj, AttachmentRef):
                    attachments.append(AttachmentInfo(obj.name, obj.media_type, obj.log_time, obj.create_time, obj.size, obj.offset))
                elif isinstance(obj, Chunk):
                    buf, offs, ops = walker.open_chunk(obj, at)
                    for off in offs[ops == Opcode.SCHEMA].tolist() + offs[ops == Opcode.CHANNEL].tolist():
                        inner = rec.parse(buf[off], memoryview(buf)[off + 9 : off + 9 + struct.unpack_from("<Q", buf, off + 1)[0]])
                        (self._schemas if buf[off] == Opcode.SCHEMA else self._raw_channels)[inner.id] = inner
        except WalkError as exc:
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
                raw_offs = entries[:, 1]
                if int(raw_offs.max()) + rec.MESSAGE_HEADER > buf.size:
                    raise self._corrupt(f"message index of channel {cid} points past the chunk at byte {ci.chunk_start_offset}")
                offs = raw_offs.astype(np.int64)
                lens = buf[(offs + 1)[:, None] + np.arange(8)].copy().view("<u8").ravel()
                if np.any(buf[offs] != Opcode.MESSAGE) or np.any(lens > buf.size - offs - rec.RECORD_PREFIX) or np.any(lens < rec.MESSAGE_HEADER - rec.RECORD_PREFIX):
                    raise self._corrupt(f"message index of channel {cid} in the chunk at byte {ci.chunk_start_offset} points at something not a whole Message record")
                yield cid, (entries[:, 0], buf, offs)

    def _scan_messages(self, channel_ids: set[int] | None, lo: int, hi: int) -> Iterator[tuple[int, int, bytes]]:
        """(channel id, log time, whole Message record) by a sequential scan, file order."""
        walker = RecordWalker(self.f, self.size, validate_crcs=False)
        try:
            for at, _opcode, obj in walker:
                if isinstance(obj, Message):
                    found = [(obj.channel_id, obj.log_time, rec.message(obj.channel_id, obj.sequence, obj.log_time, obj.publish_time, obj.data))]
                elif isinstance(obj, Chunk):
                    buf, offs, ops = walker.open_chunk(obj, at)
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
        except WalkError as exc:
            if exc.reason.startswith("truncated"):
                return  # an unfinished file (live or killed writer): the whole records are readable
            raise self._corrupt(exc.reason) from None
