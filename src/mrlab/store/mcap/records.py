"""MCAP record codec: byte layouts of every record (spec: mcap.dev/spec), built with
`struct` and parsed with bounds checks, so a truncated or garbled record becomes a
`RecordError` naming what is wrong instead of a short read or a `struct.error`.

Parsed records are the `mcap.records` dataclasses, so callers can mix this codec with
the `mcap` package's reader.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator

import numpy as np
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = b"\x89MCAP0\r\n"
RECORD_PREFIX = 9  # opcode u8 + length u64
MESSAGE_HEADER = 31  # prefix + channel u16 + sequence u32 + log_time u64 + publish_time u64
FOOTER_RECORD = RECORD_PREFIX + 20

# The fixed part of a Message record, for building many records at once with numpy.
MESSAGE_HEADER_DTYPE = np.dtype(
    [
        ("opcode", "u1"),
        ("length", "<u8"),
        ("channel_id", "<u2"),
        ("sequence", "<u4"),
        ("log_time", "<u8"),
        ("publish_time", "<u8"),
    ]
)
assert MESSAGE_HEADER_DTYPE.itemsize == MESSAGE_HEADER

_U64 = struct.Struct("<Q")
_PREFIX = struct.Struct("<BQ")


class RecordError(ValueError):
    """A record body that does not parse (short, or a length field past its end)."""


def record(opcode: int, body: bytes) -> bytes:
    return _PREFIX.pack(opcode, len(body)) + body


def _str(s: str) -> bytes:
    b = s.encode()
    return struct.pack("<I", len(b)) + b


def _map(m: dict[str, str]) -> bytes:
    body = b"".join(_str(k) + _str(v) for k, v in m.items())
    return struct.pack("<I", len(body)) + body


def header(profile: str, library: str) -> bytes:
    return record(Opcode.HEADER, _str(profile) + _str(library))


def schema(schema_id: int, name: str, encoding: str, data: bytes) -> bytes:
    return record(Opcode.SCHEMA, struct.pack("<H", schema_id) + _str(name) + _str(encoding) + struct.pack("<I", len(data)) + data)


def channel(channel_id: int, schema_id: int, topic: str, message_encoding: str, metadata: dict[str, str]) -> bytes:
    return record(Opcode.CHANNEL, struct.pack("<HH", channel_id, schema_id) + _str(topic) + _str(message_encoding) + _map(metadata))


def message(channel_id: int, sequence: int, log_time: int, publish_time: int, data: bytes) -> bytes:
    return record(Opcode.MESSAGE, struct.pack("<HIQQ", channel_id, sequence, log_time, publish_time) + data)


def message_index(channel_id: int, entries: np.ndarray) -> bytes:
    """`entries`: (n, 2) uint64 of (log_time, offset in the uncompressed chunk)."""
    payload = np.ascontiguousarray(entries, dtype="<u8").tobytes()
    return record(Opcode.MESSAGE_INDEX, struct.pack("<HI", channel_id, len(payload)) + payload)


def chunk_prefix(start: int, end: int, uncompressed_size: int, crc: int, compression: str, compressed_size: int) -> bytes:
    """Everything of a Chunk record before its (compressed) records."""
    fields = struct.pack("<QQQI", start, end, uncompressed_size, crc) + _str(compression) + _U64.pack(compressed_size)
    return _PREFIX.pack(Opcode.CHUNK, len(fields) + compressed_size) + fields


def chunk_index(ci: ChunkIndex) -> bytes:
    offsets = b"".join(struct.pack("<HQ", k, v) for k, v in ci.message_index_offsets.items())
    body = (
        struct.pack("<QQQQ", ci.message_start_time, ci.message_end_time, ci.chunk_start_offset, ci.chunk_length)
        + struct.pack("<I", len(offsets))
        + offsets
        + _U64.pack(ci.message_index_length)
        + _str(ci.compression)
        + struct.pack("<QQ", ci.compressed_size, ci.uncompressed_size)
    )
    return record(Opcode.CHUNK_INDEX, body)


def statistics(st: Statistics) -> bytes:
    counts = b"".join(struct.pack("<HQ", k, v) for k, v in sorted(st.channel_message_counts.items()))
    body = struct.pack(
        "<QHIIIIQQI",
        st.message_count,
        st.schema_count,
        st.channel_count,
        st.attachment_count,
        st.metadata_count,
        st.chunk_count,
        st.message_start_time,
        st.message_end_time,
        len(counts),
    )
    return record(Opcode.STATISTICS, body + counts)


def metadata(name: str, values: dict[str, str]) -> bytes:
    return record(Opcode.METADATA, _str(name) + _map(values))


def metadata_index(offset: int, length: int, name: str) -> bytes:
    return record(Opcode.METADATA_INDEX, struct.pack("<QQ", offset, length) + _str(name))


def attachment_prefix(log_time: int, create_time: int, name: str, media_type: str, data_size: int) -> bytes:
    """An Attachment record up to its data; the data and a u32 CRC follow. The CRC covers
    every byte of the body before it (this prefix's fields and the data)."""
    fields = struct.pack("<QQ", log_time, create_time) + _str(name) + _str(media_type) + _U64.pack(data_size)
    return _PREFIX.pack(Opcode.ATTACHMENT, len(fields) + data_size + 4) + fields


def attachment_index(ai: AttachmentIndex) -> bytes:
    body = struct.pack("<QQQQQ", ai.offset, ai.length, ai.log_time, ai.create_time, ai.data_size) + _str(ai.name) + _str(ai.media_type)
    return record(Opcode.ATTACHMENT_INDEX, body)


def data_end(crc: int) -> bytes:
    return record(Opcode.DATA_END, struct.pack("<I", crc))


def summary_offset(group_opcode: int, start: int, length: int) -> bytes:
    return record(Opcode.SUMMARY_OFFSET, struct.pack("<BQQ", group_opcode, start, length))


def footer_prefix(summary_start: int, summary_offset_start: int) -> bytes:
    """The Footer up to its CRC (the summary CRC covers these bytes too)."""
    return _PREFIX.pack(Opcode.FOOTER, 20) + struct.pack("<QQ", summary_start, summary_offset_start)


# ---------------------------------------------------------------------------- parsing


class Cursor:
    """Reads little-endian fields from a record body; every read is bounds-checked."""

    __slots__ = ("buf", "pos", "end")

    def __init__(self, buf: bytes | memoryview, pos: int = 0, end: int | None = None) -> None:
        self.buf = memoryview(buf)
        self.pos = pos
        self.end = len(self.buf) if end is None else end

    def take(self, n: int, what: str) -> memoryview:
        if n < 0 or self.pos + n > self.end:
            raise RecordError(f"{what} needs {n} bytes at body offset {self.pos}, only {self.end - self.pos} left")
        out = self.buf[self.pos : self.pos + n]
        self.pos += n
        return out

    def u8(self, what: str) -> int:
        return self.take(1, what)[0]

    def u16(self, what: str) -> int:
        return int.from_bytes(self.take(2, what), "little")

    def u32(self, what: str) -> int:
        return int.from_bytes(self.take(4, what), "little")

    def u64(self, what: str) -> int:
        return int.from_bytes(self.take(8, what), "little")

    def string(self, what: str) -> str:
        n = self.u32(what + " length")
        try:
            return str(self.take(n, what), "utf-8")
        except UnicodeDecodeError as exc:
            raise RecordError(f"{what} is not UTF-8: {exc}") from None

    def bytes_(self, n: int, what: str) -> bytes:
        return bytes(self.take(n, what))

    def str_map(self, what: str) -> dict[str, str]:
        n = self.u32(what + " length")
        sub = Cursor(self.take(n, what))
        out: dict[str, str] = {}
        while sub.pos < sub.end:
            k = sub.string(what + " key")
            out[k] = sub.string(what + " value")
        return out

    def id_map(self, what: str) -> dict[int, int]:
        n = self.u32(what + " length")
        if n % 10:
            raise RecordError(f"{what} length {n} is not a multiple of 10")
        raw = self.take(n, what)
        arr = np.frombuffer(raw, dtype=np.dtype([("k", "<u2"), ("v", "<u8")]))
        return {int(k): int(v) for k, v in zip(arr["k"], arr["v"])}


def parse(opcode: int, body: bytes | memoryview):
    """Parse one record body into its `mcap.records` dataclass; None for unknown opcodes.
    Trailing bytes after the known fields are ignored (spec: forward compatibility)."""
    c = Cursor(body)
    if opcode == Opcode.MESSAGE:
        ch, seq, log, pub = c.u16("channel_id"), c.u32("sequence"), c.u64("log_time"), c.u64("publish_time")
        return Message(channel_id=ch, sequence=seq, log_time=log, publish_time=pub, data=bytes(c.buf[c.pos :]))
    if opcode == Opcode.CHANNEL:
        cid, sid = c.u16("id"), c.u16("schema_id")
        return Channel(id=cid, schema_id=sid, topic=c.string("topic"), message_encoding=c.string("message_encoding"), metadata=c.str_map("metadata"))
    if opcode == Opcode.SCHEMA:
        sid, name, enc = c.u16("id"), c.string("name"), c.string("encoding")
        return Schema(id=sid, name=name, encoding=enc, data=c.bytes_(c.u32("data length"), "data"))
    if opcode == Opcode.HEADER:
        return Header(profile=c.string("profile"), library=c.string("library"))
    if opcode == Opcode.FOOTER:
        return Footer(summary_start=c.u64("summary_start"), summary_offset_start=c.u64("summary_offset_start"), summary_crc=c.u32("summary_crc"))
    if opcode == Opcode.CHUNK:
        start, end, usize, crc = c.u64("message_start_time"), c.u64("message_end_time"), c.u64("uncompressed_size"), c.u32("uncompressed_crc")
        comp = c.string("compression")
        data = c.take(c.u64("records length"), "records")
        return Chunk(message_start_time=start, message_end_time=end, uncompressed_size=usize, uncompressed_crc=crc, compression=comp,
                     data=data)  # type: ignore[arg-type]  # mcap types it bytes; a view of the body, not a copy of the chunk
    if opcode == Opcode.MESSAGE_INDEX:
        ch = c.u16("channel_id")
        n = c.u32("records length")
        if n % 16:
            raise RecordError(f"message index length {n} is not a multiple of 16")
        entries = np.frombuffer(c.take(n, "records"), dtype="<u8").reshape(-1, 2)
        return MessageIndex(channel_id=ch, records=entries)  # type: ignore[arg-type]
    if opcode == Opcode.CHUNK_INDEX:
        fast = _chunk_index_fast(body)
        if fast is not None:
            return fast
        start, end, off, length = c.u64("message_start_time"), c.u64("message_end_time"), c.u64("chunk_start_offset"), c.u64("chunk_length")
        offsets = c.id_map("message_index_offsets")
        mil = c.u64("message_index_length")
        comp = c.string("compression")
        return ChunkIndex(
            message_start_time=start,
            message_end_time=end,
            chunk_start_offset=off,
            chunk_length=length,
            message_index_offsets=offsets,
            message_index_length=mil,
            compression=comp,
            compressed_size=c.u64("compressed_size"),
            uncompressed_size=c.u64("uncompressed_size"),
        )
    if opcode == Opcode.ATTACHMENT:
        log, create = c.u64("log_time"), c.u64("create_time")
        name, media = c.string("name"), c.string("media_type")
        payload = c.bytes_(c.u64("data length"), "data")
        c.u32("crc")
        return Attachment(log_time=log, create_time=create, name=name, media_type=media, data=payload)
    if opcode == Opcode.ATTACHMENT_INDEX:
        off, n, log, create, size = (c.u64(f) for f in ("offset", "length", "log_time", "create_time", "data_size"))
        return AttachmentIndex(offset=off, length=n, log_time=log, create_time=create, data_size=size,
                               name=c.string("name"), media_type=c.string("media_type"))
    if opcode == Opcode.STATISTICS:
        mc, sc = c.u64("message_count"), c.u16("schema_count")
        chc, ac, mdc, ckc = (c.u32(f) for f in ("channel_count", "attachment_count", "metadata_count", "chunk_count"))
        start, end = c.u64("message_start_time"), c.u64("message_end_time")
        return Statistics(
            message_count=mc,
            schema_count=sc,
            channel_count=chc,
            attachment_count=ac,
            metadata_count=mdc,
            chunk_count=ckc,
            message_start_time=start,
            message_end_time=end,
            channel_message_counts=c.id_map("channel_message_counts"),
        )
    if opcode == Opcode.METADATA:
        return Metadata(name=c.string("name"), metadata=c.str_map("metadata"))
    if opcode == Opcode.METADATA_INDEX:
        off, length = c.u64("offset"), c.u64("length")
        return MetadataIndex(offset=off, length=length, name=c.string("name"))
    if opcode == Opcode.SUMMARY_OFFSET:
        return SummaryOffset(group_opcode=c.u8("group_opcode"), group_start=c.u64("group_start"), group_length=c.u64("group_length"))
    if opcode == Opcode.DATA_END:
        return DataEnd(data_section_crc=c.u32("data_section_crc"))
    return None


_CI_HEAD = struct.Struct("<QQQQI")
_CI_TAIL = struct.Struct("<QI")
_QQ = struct.Struct("<QQ")
_ID_MAP = np.dtype([("k", "<u2"), ("v", "<u8")])


def _chunk_index_fast(body) -> ChunkIndex | None:
    """ChunkIndex parsed with a few struct calls (summaries hold thousands); None when the
    record is malformed, so the checked path reports what is wrong."""
    try:
        start, end, off, length, n = _CI_HEAD.unpack_from(body, 0)
        if n % 10:
            return None
        ids = np.frombuffer(body, dtype=_ID_MAP, count=n // 10, offset=36)
        pos = 36 + n
        mil, clen = _CI_TAIL.unpack_from(body, pos)
        pos += 12
        comp = str(body[pos : pos + clen], "utf-8")
        if len(comp.encode()) != clen:
            return None
        csize, usize = _QQ.unpack_from(body, pos + clen)
    except (struct.error, ValueError, UnicodeDecodeError):
        return None
    return ChunkIndex(
        message_start_time=start,
        message_end_time=end,
        chunk_start_offset=off,
        chunk_length=length,
        message_index_offsets=dict(zip(ids["k"].tolist(), ids["v"].tolist())),
        message_index_length=mil,
        compression=comp,
        compressed_size=csize,
        uncompressed_size=usize,
    )


def opcode_name(opcode: int) -> str:
    try:
        return Opcode(opcode).name
    except ValueError:
        return f"opcode 0x{opcode:02x}"


def walk(buf: bytes | memoryview, base: int = 0) -> Iterator[tuple[int, int, memoryview]]:
    """(offset, opcode, body) of each record in a buffer (a chunk's records, a summary).
    Raises `RecordError` naming the offset (plus `base`) of a record that runs past the end."""
    view = memoryview(buf)
    pos, end = 0, len(view)
    while pos < end:
        if pos + RECORD_PREFIX > end:
            raise RecordError(f"truncated record prefix at byte {base + pos}")
        opcode, length = _PREFIX.unpack_from(view, pos)
        if length > end - pos - RECORD_PREFIX:
            raise RecordError(f"{opcode_name(opcode)} record at byte {base + pos} has length {length}, only {end - pos - RECORD_PREFIX} bytes left")
        yield pos, opcode, view[pos + RECORD_PREFIX : pos + RECORD_PREFIX + length]
        pos += RECORD_PREFIX + length


def message_offsets(buf: bytes | memoryview) -> tuple[np.ndarray, np.ndarray]:
    """Offsets and opcodes of the records in a chunk's decompressed buffer. Vectorised when
    every record has the length of the first (fixed-layout runs); a walk otherwise."""
    view = memoryview(buf)
    n = len(view)
    if n >= RECORD_PREFIX:
        first_len = _U64.unpack_from(view, 1)[0] + RECORD_PREFIX
        if first_len and n % first_len == 0:
            arr = np.frombuffer(view, dtype=np.uint8).reshape(-1, first_len)
            lens = arr[:, 1:9].copy().view("<u8").ravel()
            if np.all(lens == first_len - RECORD_PREFIX):
                return np.arange(0, n, first_len, dtype=np.int64), arr[:, 0].copy()
    offs, ops = [], []
    for off, op, _ in walk(view):
        offs.append(off)
        ops.append(op)
    return np.asarray(offs, dtype=np.int64), np.asarray(ops, dtype=np.uint8)
