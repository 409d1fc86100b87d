"""Streaming MCAP writer for run files: fixed-layout sample topics go in as whole
columns, and their Message records are built many at once with a numpy structured dtype,
interleaved in log-time order, cut into chunks, compressed and indexed.

File layout: magic, Header, then in the data section Schema/Channel/Metadata/Attachment
records at top level (written when added) and Chunks, each followed by one MessageIndex
per channel; `finish()` adds DataEnd, the summary (schemas, channels, statistics, chunk,
attachment and metadata indexes), summary offsets, Footer and magic. After `flush()` the
bytes on disk are a valid prefix that `recover.recover` turns into a complete file.
"""

from __future__ import annotations

import bisect
import os
import threading
import zlib
from collections import deque
from collections.abc import Iterable, Mapping
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import BinaryIO

import numpy as np
from mcap.opcode import Opcode
from mcap.records import AttachmentIndex, Channel, ChunkIndex, MetadataIndex, Schema, Statistics

from mrlab.schemas import TopicSpec, registry
from mrlab.signals import TopicFrame
from mrlab.store.mcap import records as rec
from mrlab.store.mcap.frames import interleave, sample_rows
from mrlab.store.mcap.summary import AttachmentInfo, ChannelInfo, McapSummary

LIBRARY = "mrlab"
COMPRESSIONS = ("zstd", "lz4", "")
_ATTACHMENT_PIECE = 1 << 20


class RunMcapWriter:
    """Writes one run MCAP to `fileobj` (a binary file opened for writing).

    `chunk_size` is the target uncompressed chunk size in bytes; `compression` is "zstd",
    "lz4" or "" (none). `block_samples` bounds how many samples of the densest topic
    `write_frames` turns into records at a time (memory per call stays bounded).
    `threads` > 1 compresses chunks on that many worker threads (zstd runs without the
    GIL); chunks are still written in order, at most `threads` in flight.
    """

    def __init__(
        self,
        fileobj: BinaryIO,
        *,
        chunk_size: int = 1 << 20,
        compression: str = "zstd",
        profile: str = "mrlab",
        compression_level: int = 3,
        block_samples: int = 1 << 16,
        library: str = LIBRARY,
        threads: int = 1,
    ) -> None:
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression must be one of {COMPRESSIONS}, got {compression!r}")
        if chunk_size < 1:
            raise ValueError(f"chunk_size must be positive, got {chunk_size}")
        if block_samples < 1:
            raise ValueError(f"block_samples must be positive, got {block_samples}")
        self._f = fileobj
        self.chunk_size = int(chunk_size)
        self.compression = compression
        self.block_samples = int(block_samples)
        self._level = compression_level
        self._compress = self._make_compressor()
        self._threads = max(1, int(threads))
        self._pool = ThreadPoolExecutor(self._threads, thread_name_prefix="mcap-zstd") if self._threads > 1 and compression else None
        self._inflight: deque = deque()
        self._local = threading.local()
        self._pos = 0
        self._crc = 0
        self._schemas: dict[tuple[str, str, bytes], int] = {}
        self._schema_records: list[bytes] = []
        self._channel_records: dict[int, bytes] = {}
        self._channel_topic: dict[int, str] = {}
        self._topic_channel: dict[str, int] = {}  # registered (registry) topics
        self._specs: dict[int, TopicSpec] = {}
        self._seq: dict[int, int] = {}
        self._counts: dict[int, int] = {}
        self._bounds: dict[int, tuple[int, int]] = {}  # channel -> (first, last) log time written
        self._infos: dict[int, tuple[str, str, int, dict[str, str]]] = {}  # channel -> topic, encoding, schema, metadata
        self._schema_objs: dict[int, Schema] = {}
        self._metadata: list[tuple[str, dict[str, str]]] = []
        self._stats: Statistics | None = None
        self._profile, self._library = profile, library
        self._t_min: int | None = None
        self._t_max: int | None = None
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._pend_buf: list[np.ndarray] = []
        self._pend_off: list[np.ndarray] = []
        self._pend_ch: list[np.ndarray] = []
        self._pend_t: list[np.ndarray] = []
        self._pend_bytes = 0
        self._queue: list[tuple[int, int, bytes]] = []  # (log time, channel, record), sorted
        self._finished = False
        self._out(rec.MAGIC)
        self._out(rec.header(profile, library))

    # ------------------------------------------------------------------ channels

    def _make_compressor(self):
        if self.compression == "zstd":
            import zstandard  # deferred: start-up time (issue 19), loads zstandard only when used

            return zstandard.ZstdCompressor(level=self._level).compress
        if self.compression == "lz4":
            import lz4.frame  # deferred: start-up time (issue 19), loads lz4 only when used

            return lz4.frame.compress
        return bytes

    def register_topic(self, topic: str) -> int:
        """Channel id of a registry topic (protobuf, schema from `schemas/`); idempotent."""
        if topic in self._topic_channel:
            return self._topic_channel[topic]
        reg = registry()
        spec = reg.topics.get(topic)
        if spec is None:
            raise ValueError(f"topic {topic!r} is not in the registry (schemas/topics.toml); use add_channel for passthrough")
        cid = self.add_channel(
            topic,
            message_encoding="protobuf",
            schema_name=spec.message,
            schema_encoding="protobuf",
            schema_data=reg.schema_data(spec.message),
        )
        self._topic_channel[topic] = cid
        self._specs[cid] = spec
        return cid

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Schema id for (name, encoding, data), written once; 0 for the empty schema."""
        data = bytes(data)
        if not name and not encoding and not data:
            return 0
        key = (name, encoding, data)
        if key not in self._schemas:
            sid = len(self._schemas) + 1
            if sid > 0xFFFF:
                raise ValueError("more than 65535 schemas")
            self._schemas[key] = sid
            r = rec.schema(sid, name, encoding, data)
            self._schema_objs[sid] = Schema(id=sid, name=name, encoding=encoding, data=data)
            self._schema_records.append(r)
            self._out(r)
        return self._schemas[key]

    def add_channel(
        self,
        topic: str,
        *,
        message_encoding: str,
        schema_name: str,
        schema_encoding: str,
        schema_data: bytes,
        metadata: Mapping[str, str] | None = None,
    ) -> int:
        """A new channel (any encoding, for passthrough of rig channels); returns its id.
        An empty schema (name, encoding and data all empty) gives schema id 0."""
        self._check_open()
        sid = self.add_schema(schema_name, schema_encoding, schema_data)
        cid = len(self._channel_records) + 1
        if cid > 0xFFFF:
            raise ValueError("more than 65535 channels")
        meta = {str(k): str(v) for k, v in (metadata or {}).items()}
        r = rec.channel(cid, sid, topic, message_encoding, meta)
        self._channel_records[cid] = r
        self._channel_topic[cid] = topic
        self._infos[cid] = (topic, message_encoding, sid, meta)
        self._seq[cid] = 0
        self._counts[cid] = 0
        self._out(r)
        return cid

    @property
    def channels(self) -> dict[str, int]:
        """Registered (registry) topics and their channel ids."""
        return dict(self._topic_channel)

    # ------------------------------------------------------------------ messages

    def write_frames(self, frames: Mapping[str, TopicFrame]) -> int:
        """Write sample topics (fixed-layout registry messages), one message per sample,
        interleaved in log-time order across topics (ties keep the dict order). Frames may
        have different time bases. Returns the number of messages written."""
        self._check_open()
        groups: list[tuple[np.ndarray, list[tuple[int, TopicSpec, dict]]]] = []
        for topic, frame in frames.items():
            cid = self.register_topic(topic)
            spec = self._specs[cid]
            if not spec.fixed:
                raise ValueError(f"topic {topic!r} ({spec.message}) has no fixed layout; use write_message")
            names = {f.name for f in spec.fields}
            for col in frame.columns:
                if col not in names:
                    raise ValueError(f"topic {topic!r}: unknown field {col!r}; fields are {sorted(names)}")
            t = np.asarray(frame.t_ns, dtype=np.int64)
            if t.ndim != 1:
                raise ValueError(f"topic {topic!r}: t_ns must be 1-D")
            if t.size and t.min() < 0:
                raise ValueError(f"topic {topic!r}: t_ns has negative times (MCAP log times are unsigned)")
            if t.size == 0:
                continue
            item = (cid, spec, frame.columns)
            for gt, items in groups:
                if gt is t or (gt.shape == t.shape and np.array_equal(gt, t)):
                    items.append(item)
                    break
            else:
                groups.append((t, [item]))
        if not groups:
            return 0
        # time windows holding at most block_samples of the densest time base
        densest = max(groups, key=lambda g: g[0].size)[0]
        if densest.size <= self.block_samples or not all(_is_sorted(g[0]) for g in groups):
            edges = [None]  # unsorted time bases are written in one piece
        else:
            edges = list(densest[self.block_samples :: self.block_samples])
            edges.append(None)
        lo = [0] * len(groups)
        total = 0
        for edge in edges:
            parts = []
            for gi, (t, items) in enumerate(groups):
                if edge is None:
                    hi = t.size
                else:
                    hi = max(lo[gi], int(np.searchsorted(t, edge, "left")))
                if hi > lo[gi]:
                    parts.append((t[lo[gi] : hi], [(cid, spec, {k: v[lo[gi] : hi] for k, v in cols.items()}) for cid, spec, cols in items]))
                lo[gi] = hi
            if parts:
                total += self._write_groups(parts)
        return total

    def _sequences(self, cid: int, n: int) -> np.ndarray:
        base = self._seq[cid]
        self._seq[cid] = base + n
        return ((base + np.arange(n, dtype=np.uint64)) & np.uint64(0xFFFFFFFF)).astype(np.uint32)

    def _write_groups(self, parts: list[tuple[np.ndarray, list[tuple[int, TopicSpec, dict]]]]) -> int:
        groups = []
        for t, items in parts:
            rows, rel = sample_rows(t, [(cid, spec, cols, self._sequences(cid, t.size)) for cid, spec, cols in items])
            groups.append((t, [cid for cid, _, _ in items], rows, rel))
        buf, offs, ch, tt = interleave(groups)
        self._append(buf, offs, ch, tt)
        return int(offs.size)

    def write_message(
        self,
        channel_id: int,
        log_time_ns: int,
        data: bytes,
        publish_time_ns: int | None = None,
        sequence: int | None = None,
    ) -> None:
        """One message of any size (events, verdicts, passthrough), in call order."""
        self._check_open()
        if channel_id not in self._channel_records:
            raise ValueError(f"channel_id {channel_id} was not added to this writer")
        if log_time_ns < 0 or (publish_time_ns is not None and publish_time_ns < 0):
            raise ValueError(f"log_time_ns/publish_time_ns must be >= 0, got {log_time_ns}/{publish_time_ns}")
        if sequence is None:
            sequence = self._seq[channel_id] & 0xFFFFFFFF
            self._seq[channel_id] += 1
        pub = log_time_ns if publish_time_ns is None else publish_time_ns
        r = rec.message(channel_id, sequence, int(log_time_ns), int(pub), bytes(data))
        self._append(
            np.frombuffer(r, dtype=np.uint8),
            np.zeros(1, dtype=np.int64),
            np.asarray([channel_id], dtype=np.uint16),
            np.asarray([log_time_ns], dtype=np.uint64),
        )

    def write_message_records(self, buf: np.ndarray | bytes, offsets: np.ndarray, channel_map: Mapping[int, int] | None = None) -> int:
        """Write already-serialised Message records (e.g. a chunk's records of another
        file) lying back to back in `buf` at `offsets`, keeping their times and sequence.
        `channel_map` renumbers channel ids (source id -> id in this writer)."""
        self._check_open()
        arr = np.frombuffer(buf, dtype=np.uint8) if isinstance(buf, (bytes, bytearray, memoryview)) else buf
        offsets = np.asarray(offsets, dtype=np.int64)
        if offsets.size == 0:
            return 0
        if np.any(arr[offsets] != Opcode.MESSAGE):
            raise ValueError("offsets must point at Message records")
        ch = _gather_uint(arr, offsets + 9, 2)
        if channel_map:
            src = np.fromiter(channel_map.keys(), dtype=np.int64)
            dst = np.fromiter(channel_map.values(), dtype=np.int64)
            table = np.full(max(int(src.max()), int(ch.max())) + 1, -1, dtype=np.int64)
            table[src] = dst
            new = table[ch.astype(np.int64)]
            if np.any(new < 0):
                raise ValueError(f"channel ids {sorted(set(ch[new < 0].tolist()))} have no entry in channel_map")
            arr = arr.copy()
            ch = new.astype(np.uint16)
            arr[(offsets + 9)[:, None] + np.arange(2)] = ch.view(np.uint8).reshape(-1, 2)
        unknown = set(np.unique(ch).tolist()) - set(self._channel_records)
        if unknown:
            raise ValueError(f"channel ids {sorted(unknown)} were not added to this writer")
        t = _gather_uint(arr, offsets + 15, 8)
        lengths = _gather_uint(arr, offsets + 1, 8).astype(np.int64) + rec.RECORD_PREFIX
        # pack the records contiguously (they may be separated by other records)
        if offsets[0] == 0 and np.array_equal(offsets[1:], np.cumsum(lengths)[:-1]) and int(lengths.sum()) == arr.size:
            packed, new_offs = arr, offsets - offsets[0]
        else:
            new_offs = np.concatenate(([0], np.cumsum(lengths)[:-1])).astype(np.int64)
            packed = np.concatenate([arr[o : o + n] for o, n in zip(offsets.tolist(), lengths.tolist())])
        for cid, cnt in zip(*np.unique(ch, return_counts=True)):
            self._seq[int(cid)] += int(cnt)
        self._append(packed, new_offs, ch, t)
        return int(offsets.size)

    def queue_message(self, channel_id: int, log_time_ns: int, data: bytes) -> None:
        """A sparse message (event, verdict, transform) held until the records written
        reach its log time, then merged among them in time order, so it lands in the chunk
        of its time and chunk time ranges do not overlap; the rest go out at flush/finish."""
        self._check_open()
        if channel_id not in self._channel_records:
            raise ValueError(f"channel_id {channel_id} was not added to this writer")
        if log_time_ns < 0:
            raise ValueError(f"log_time_ns must be >= 0, got {log_time_ns}")
        seq = self._seq[channel_id] & 0xFFFFFFFF
        self._seq[channel_id] += 1
        bisect.insort(self._queue, (int(log_time_ns), channel_id, rec.message(channel_id, seq, int(log_time_ns), int(log_time_ns), bytes(data))),
                      key=lambda q: q[0])

    def _release(self, buf: np.ndarray, offs: np.ndarray, ch: np.ndarray, t: np.ndarray, upto: int | None):
        """Merge the queued messages up to log time `upto` (all: None) into a batch of
        contiguous records in offset order, each before the first record later than it."""
        k = len(self._queue) if upto is None else bisect.bisect_right(self._queue, upto, key=lambda q: q[0])
        if k == 0:
            return buf, offs, ch, t
        items, self._queue = self._queue[:k], self._queue[k:]
        te = np.fromiter((q[0] for q in items), dtype=np.uint64, count=k)
        lens = np.fromiter((len(q[2]) for q in items), dtype=np.int64, count=k)
        pos = np.searchsorted(t, te, "right") if t.size and _is_sorted(t) else np.full(k, t.size)
        cut = np.append(offs, buf.size)[pos]
        pieces, prev = [], 0
        for c, q in zip(cut.tolist(), items):
            pieces += [buf[prev:c], np.frombuffer(q[2], dtype=np.uint8)]
            prev = c
        pieces.append(buf[prev:])
        shift = np.cumsum(np.bincount(pos, weights=lens, minlength=t.size + 1))[: t.size].astype(np.int64)
        e_offs = cut + np.concatenate(([0], np.cumsum(lens)[:-1]))
        all_offs = np.concatenate((offs + shift, e_offs))
        order = np.argsort(all_offs, kind="stable")
        e_ch = np.fromiter((q[1] for q in items), dtype=np.uint16, count=k)
        return (np.concatenate(pieces), all_offs[order], np.concatenate((ch.astype(np.uint16), e_ch))[order],
                np.concatenate((t.astype(np.uint64), te))[order])

    def _append(self, buf: np.ndarray, offs: np.ndarray, ch: np.ndarray, t: np.ndarray) -> None:
        if self._queue and t.size and self._queue[0][0] <= int(t.max()):
            buf, offs, ch, t = self._release(buf, offs, ch, t, int(t.max()))
        self._pend_buf.append(buf)
        self._pend_off.append(offs)
        self._pend_ch.append(ch)
        self._pend_t.append(t)
        self._pend_bytes += buf.size
        if self._pend_bytes >= self.chunk_size:
            self._cut(final=False)

    def _cut(self, final: bool) -> None:
        if not self._pend_buf:
            return
        # the pending records are the pieces before the last (a remainder under chunk_size,
        # usually) and the last, read as one buffer without joining them: only a chunk that
        # straddles the two is copied together (joining all cost a copy of every block)
        head, last = self._pend_buf[:-1], self._pend_buf[-1]
        joined = head[0] if len(head) == 1 else (np.concatenate(head) if head else last[:0])
        r = joined.size
        if len(self._pend_buf) == 1:
            offs, ch, t = self._pend_off[0], self._pend_ch[0], self._pend_t[0]
        else:
            shifts = np.cumsum([0] + [b.size for b in self._pend_buf[:-1]])
            offs = np.concatenate([o + s for o, s in zip(self._pend_off, shifts)])
            ch = np.concatenate(self._pend_ch)
            t = np.concatenate(self._pend_t)
        self._pend_buf, self._pend_off, self._pend_ch, self._pend_t = [], [], [], []
        self._pend_bytes = 0
        total = r + last.size

        def piece(a: int, b: int) -> np.ndarray:
            """Bytes [a, b) of the pending records."""
            if a >= r:
                return last[a - r : b - r]
            if b <= r:
                return joined[a:b]
            return np.concatenate((joined[a:], last[: b - r]))

        ends = np.empty_like(offs)
        ends[:-1] = offs[1:]
        ends[-1:] = total
        i, n = 0, offs.size
        while i < n:
            start = int(offs[i])
            if not final and total - start < self.chunk_size:
                break
            k = max(int(np.searchsorted(ends, start + self.chunk_size, "right")), i + 1)
            end = int(ends[k - 1])
            self._emit_chunk(piece(start, end), offs[i:k] - start, ch[i:k], t[i:k])
            i = k
        if i < n:
            start = int(offs[i])
            rest = piece(start, total).copy()
            self._pend_buf, self._pend_off = [rest], [offs[i:] - start]
            self._pend_ch, self._pend_t = [ch[i:].copy()], [t[i:].copy()]
            self._pend_bytes = rest.size

    def _emit_chunk(self, data: np.ndarray, offs: np.ndarray, ch: np.ndarray, t: np.ndarray) -> None:
        """Compress (on the worker threads, which zstd/zlib run without the GIL) and write
        chunks in order; at most `threads` chunks are in flight."""
        raw = data.data if data.flags.c_contiguous else np.ascontiguousarray(data).data
        if self._pool is None:
            self._write_chunk(zlib.crc32(raw), self._compress(raw), data.size, offs, ch, t)
            return
        self._inflight.append((self._pool.submit(self._crc_and_compress, raw), data.size, offs, ch, t))
        while len(self._inflight) > self._threads:
            self._drain_one()

    def _crc_and_compress(self, raw) -> tuple[int, bytes]:
        comp = getattr(self._local, "compress", None)
        if comp is None:
            comp = self._local.compress = self._make_compressor()
        return zlib.crc32(raw), comp(raw)

    def _drain_one(self) -> None:
        fut, size, offs, ch, t = self._inflight.popleft()
        crc, packed = fut.result()
        self._write_chunk(crc, packed, size, offs, ch, t)

    def _drain(self) -> None:
        while self._inflight:
            self._drain_one()

    def _write_chunk(self, crc: int, packed: bytes, size: int, offs: np.ndarray, ch: np.ndarray, t: np.ndarray) -> None:
        t_lo, t_hi = int(t.min()), int(t.max())
        chunk_start = self._pos
        self._out(rec.chunk_prefix(t_lo, t_hi, size, crc, self.compression, len(packed)))
        self._out(packed)
        chunk_length = self._pos - chunk_start
        order = np.lexsort((t, ch))
        ch_s = ch[order]
        cut = np.flatnonzero(np.diff(ch_s)) + 1
        bounds = np.concatenate(([0], cut, [ch_s.size]))
        index_offsets: dict[int, int] = {}
        index_start = self._pos
        entries = np.empty((ch_s.size, 2), dtype=np.uint64)
        entries[:, 0] = t[order]
        entries[:, 1] = offs[order]
        for a, b in zip(bounds[:-1], bounds[1:]):
            cid = int(ch_s[a])
            index_offsets[cid] = self._pos
            self._out(rec.message_index(cid, entries[a:b]))
            self._counts[cid] += int(b - a)
            lo, hi = int(entries[a, 0]), int(entries[b - 1, 0])  # sorted by time within the channel
            seen = self._bounds.get(cid)
            self._bounds[cid] = (lo, hi) if seen is None else (min(seen[0], lo), max(seen[1], hi))
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=t_lo,
                message_end_time=t_hi,
                chunk_start_offset=chunk_start,
                chunk_length=chunk_length,
                message_index_offsets=index_offsets,
                message_index_length=self._pos - index_start,
                compression=self.compression,
                compressed_size=len(packed),
                uncompressed_size=size,
            )
        )
        self._t_min = t_lo if self._t_min is None else min(self._t_min, t_lo)
        self._t_max = t_hi if self._t_max is None else max(self._t_max, t_hi)

    # ------------------------------------------------------------------ metadata, attachments

    def add_metadata(self, name: str, values: Mapping[str, str]) -> None:
        """A Metadata record (string to string), indexed in the summary."""
        self._check_open()
        for k, v in values.items():
            if not isinstance(k, str) or not isinstance(v, str):
                raise ValueError(f"metadata {name!r}: keys and values must be str, got {k!r}: {v!r}")
        start = self._pos
        self._out(rec.metadata(name, dict(values)))
        self._metadata.append((name, dict(values)))
        self._metadata_indexes.append(MetadataIndex(offset=start, length=self._pos - start, name=name))

    def add_attachment(
        self,
        name: str,
        media_type: str,
        data: bytes | str | os.PathLike,
        log_time_ns: int = 0,
        create_time_ns: int | None = None,
    ) -> None:
        """An Attachment record; a path streams from disk in 1 MiB pieces (CRC computed
        as it goes), so large uploads are never whole in memory."""
        if isinstance(data, (bytes, bytearray, memoryview)):
            self.add_attachment_stream(name, media_type, [bytes(data)], len(data), log_time_ns, create_time_ns)
            return
        path = Path(data)
        with open(path, "rb") as src:
            size = os.fstat(src.fileno()).st_size
            pieces = iter(lambda: src.read(_ATTACHMENT_PIECE), b"")
            self.add_attachment_stream(name, media_type, pieces, size, log_time_ns, create_time_ns)

    def add_attachment_stream(
        self,
        name: str,
        media_type: str,
        pieces: Iterable[bytes],
        size: int,
        log_time_ns: int = 0,
        create_time_ns: int | None = None,
    ) -> None:
        """An Attachment of `size` bytes given as pieces (read lazily, CRC incremental).
        ValueError, leaving the file unusable, if the pieces do not add up to `size`."""
        self._check_open()
        create = log_time_ns if create_time_ns is None else create_time_ns
        if log_time_ns < 0 or create < 0:
            raise ValueError(f"attachment {name!r}: log_time_ns/create_time_ns must be >= 0")
        start = self._pos
        prefix = rec.attachment_prefix(int(log_time_ns), int(create), name, media_type, int(size))
        self._out(prefix)
        crc = zlib.crc32(prefix[rec.RECORD_PREFIX :])
        written = 0
        for piece in pieces:
            crc = zlib.crc32(piece, crc)
            self._out(piece)
            written += len(piece)
        if written != size:
            self._finished = True  # the record length on disk is wrong: refuse to go on
            raise ValueError(f"attachment {name!r}: got {written} bytes, announced {size}")
        self._out(crc.to_bytes(4, "little"))
        self._attachment_indexes.append(
            AttachmentIndex(
                offset=start,
                length=self._pos - start,
                log_time=int(log_time_ns),
                create_time=int(create),
                data_size=int(size),
                name=name,
                media_type=media_type,
            )
        )

    # ------------------------------------------------------------------ lifecycle

    def flush(self, fsync: bool = False) -> None:
        """Close the open chunk and write it out, so a process killed after this leaves a
        file `recover` restores up to here; `fsync=True` also forces it to disk."""
        self._check_open()
        self._release_all()
        self._cut(final=True)
        self._drain()
        self._f.flush()
        if fsync:
            os.fsync(self._f.fileno())

    def _release_all(self) -> None:
        if self._queue:
            empty = np.empty(0, dtype=np.uint8)
            buf, offs, ch, t = self._release(empty, np.empty(0, np.int64), np.empty(0, np.uint16), np.empty(0, np.uint64), None)
            self._pend_buf.append(buf)
            self._pend_off.append(offs)
            self._pend_ch.append(ch)
            self._pend_t.append(t)
            self._pend_bytes += buf.size

    def finish(self, fsync: bool = False) -> Statistics:
        """Write the last chunk, DataEnd, the summary and the footer. Returns the statistics."""
        self._check_open()
        self._release_all()
        self._cut(final=True)
        self._drain()
        if self._pool is not None:
            self._pool.shutdown()
        self._out(rec.data_end(self._crc))
        stats = Statistics(
            message_count=sum(self._counts.values()),
            schema_count=len(self._schema_records),
            channel_count=len(self._channel_records),
            attachment_count=len(self._attachment_indexes),
            metadata_count=len(self._metadata_indexes),
            chunk_count=len(self._chunk_indexes),
            message_start_time=self._t_min or 0,
            message_end_time=self._t_max or 0,
            channel_message_counts=dict(self._counts),
        )
        summary_start = self._pos
        groups = [
            (Opcode.SCHEMA, self._schema_records),
            (Opcode.CHANNEL, list(self._channel_records.values())),
            (Opcode.STATISTICS, [rec.statistics(stats)]),
            (Opcode.CHUNK_INDEX, [rec.chunk_index(ci) for ci in self._chunk_indexes]),
            (Opcode.ATTACHMENT_INDEX, [rec.attachment_index(ai) for ai in self._attachment_indexes]),
            (Opcode.METADATA_INDEX, [rec.metadata_index(m.offset, m.length, m.name) for m in self._metadata_indexes]),
        ]
        summary = bytearray()
        offsets = []
        for opcode, recs in groups:
            if recs:
                blob = b"".join(recs)
                offsets.append(rec.summary_offset(opcode, summary_start + len(summary), len(blob)))
                summary += blob
        summary_offset_start = summary_start + len(summary)
        summary += b"".join(offsets)
        summary += rec.footer_prefix(summary_start, summary_offset_start)
        summary += zlib.crc32(summary).to_bytes(4, "little")
        self._out(bytes(summary))
        self._out(rec.MAGIC)
        self._f.flush()
        if fsync:
            os.fsync(self._f.fileno())
        self._finished = True
        self._stats = stats
        return stats

    def channel_records(self) -> dict[int, Channel]:
        """The channels as mcap records (what a reader's cache keeps beside the summary)."""
        return {cid: Channel(id=cid, schema_id=sid, topic=topic, message_encoding=enc, metadata=dict(meta))
                for cid, (topic, enc, sid, meta) in self._infos.items()}

    def summary(self) -> McapSummary:
        """What the finished file's summary says (as `reader.read_summary` reads it back),
        from what was written: the publisher catalogues the run without re-reading it."""
        if self._stats is None:
            raise ValueError("the writer is not finished")
        channels = {}
        for cid, (topic, encoding, sid, meta) in self._infos.items():
            schema = self._schema_objs.get(sid)
            lo, hi = self._bounds.get(cid, (None, None))
            channels[cid] = ChannelInfo(cid, topic, encoding, schema.name if schema else "",
                                        schema.encoding if schema else "", dict(meta), self._counts.get(cid, 0), lo, hi)
        attachments = [AttachmentInfo(a.name, a.media_type, a.log_time, a.create_time, a.data_size, a.offset)
                       for a in self._attachment_indexes]
        return McapSummary(self._profile, self._library, channels, dict(self._schema_objs), list(self._metadata),
                           attachments, self._stats, sorted(self._chunk_indexes, key=lambda c: c.chunk_start_offset))

    def __enter__(self) -> RunMcapWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None and not self._finished:
            self.finish()

    def _check_open(self) -> None:
        if self._finished:
            raise ValueError("the writer is finished")

    def _out(self, data: bytes | memoryview) -> None:
        self._f.write(data)
        self._crc = zlib.crc32(data, self._crc)
        self._pos += len(data) if not isinstance(data, memoryview) else data.nbytes


def _is_sorted(t: np.ndarray) -> bool:
    return bool(t.size < 2 or np.all(t[1:] >= t[:-1]))


def _gather_uint(arr: np.ndarray, at: np.ndarray, width: int) -> np.ndarray:
    dt = {2: "<u2", 4: "<u4", 8: "<u8"}[width]
    return arr[at[:, None] + np.arange(width)].copy().view(dt).ravel()
