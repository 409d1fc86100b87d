"""Copy the records of one MCAP into a `RunMcapWriter`, in file order: schemas, channels,
messages (whole chunks at a time, keeping log/publish times and sequence), attachments
(streamed) and metadata. Shared by `copy.rewrite` and `recover.recover`.

With `skip_bad_chunks` (recovery), a chunk that fails its CRC, does not decompress or
holds malformed records is dropped and counted (its message indexes, when present, say
how many messages it held), and the copy goes on with the next record."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Header, Message, MessageIndex, Metadata, Schema
from numpy.typing import NDArray

from mrlab.store.mcap import records as rec
from mrlab.store.mcap.walk import AttachmentRef, RecordWalker, WalkError, copy_range
from mrlab.store.mcap.writer import RunMcapWriter


@dataclass
class DroppedChunk:
    """A chunk left out by recovery: where it was, how long, why, and how many messages its
    indexes said it held (None when no index followed it)."""

    offset: int
    bytes: int
    reason: str
    messages: int | None = None


@dataclass
class Transfer:
    """What was copied; `error` is the first problem met (None if the file was whole)."""

    messages: int = 0
    attachments: int = 0
    metadata: int = 0
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    channel_map: dict[int, int] = field(default_factory=dict)
    last_log_time_ns: int | None = None
    header_profile: str | None = None
    data_end: bool = False
    error: WalkError | None = None
    skipped: list[DroppedChunk] = field(default_factory=list)  # chunks dropped by recovery
    orphaned: int = 0  # messages dropped because their Channel record was in a dropped chunk

    @property
    def messages_dropped(self) -> int:
        return sum(c.messages or 0 for c in self.skipped) + self.orphaned


class _Copier:
    def __init__(self, writer: RunMcapWriter, out: Transfer) -> None:
        self.w = writer
        self.out = out

    def schema(self, s: Schema) -> None:
        self.out.schemas.setdefault(s.id, s)

    def channel(self, c: Channel, at: int) -> None:
        if c.id in self.out.channel_map:
            return  # repeated channel record
        if c.schema_id == 0:
            name, enc, data = "", "", b""
        else:
            s = self.out.schemas.get(c.schema_id)
            if s is None:
                raise WalkError(f"Channel {c.topic!r} at byte {at} refers to schema {c.schema_id}, which has no Schema record before it", at)
            name, enc, data = s.name, s.encoding, s.data
        self.out.channels[c.id] = c
        self.out.channel_map[c.id] = self.w.add_channel(
            c.topic, message_encoding=c.message_encoding, schema_name=name, schema_encoding=enc, schema_data=data, metadata=c.metadata
        )

    def messages(self, buf: bytes, offs: NDArray[np.int64], at: int) -> None:
        if offs.size == 0:
            return
        arr = np.frombuffer(buf, dtype=np.uint8)
        ch = arr[(offs + 9)[:, None] + np.arange(2)].copy().view("<u2").ravel()
        missing = set(np.unique(ch).tolist()) - set(self.out.channel_map)
        if missing and self.out.skipped:  # their Channel record was in a dropped chunk
            keep = ~np.isin(ch, list(missing))
            self.out.orphaned += int(offs.size - keep.sum())
            offs, ch = offs[keep], ch[keep]
            if offs.size == 0:
                return
        elif missing:
            raise WalkError(f"messages at byte {at} are on channel(s) {sorted(missing)} with no Channel record before them", at)
        self.w.write_message_records(arr, offs, self.out.channel_map)
        t = arr[(offs + 15)[:, None] + np.arange(8)].copy().view("<u8").ravel()
        self.out.messages += int(offs.size)
        hi = int(t.max())
        self.out.last_log_time_ns = hi if self.out.last_log_time_ns is None else max(hi, self.out.last_log_time_ns)

    def chunk(self, buf: bytes, offs: NDArray[np.int64], ops: NDArray[np.uint8], at: int) -> None:
        """Inner records in order: runs of messages go in one batch each."""
        view = memoryview(buf)
        special = np.flatnonzero(ops != Opcode.MESSAGE)
        prev = 0
        for i in special.tolist() + [offs.size]:
            self.messages(buf, offs[prev:i], at)
            if i < offs.size:
                off = int(offs[i])
                length = int.from_bytes(view[off + 1 : off + 9], "little")
                try:
                    obj = rec.parse(int(ops[i]), view[off + 9 : off + 9 + length])
                except rec.RecordError as exc:
                    raise WalkError(f"bad {rec.opcode_name(int(ops[i]))} record in chunk at byte {at}: {exc}", at) from None
                if isinstance(obj, Schema):
                    self.schema(obj)
                elif isinstance(obj, Channel):
                    self.channel(obj, at)
            prev = i + 1


def transfer(src: str | os.PathLike, writer: RunMcapWriter, *, stop_at_error: bool, skip_bad_chunks: bool = False) -> Transfer:
    """Copy `src` into `writer`. With `stop_at_error`, the first bad or truncated record
    ends the copy (recorded in `.error`); otherwise it propagates as WalkError. With
    `skip_bad_chunks`, a bad chunk is dropped (recorded in `.skipped`) and the copy goes on."""
    path = Path(src)
    out = Transfer()
    copier = _Copier(writer, out)
    with open(path, "rb") as f, open(path, "rb") as side:
        walker = RecordWalker(f, os.fstat(f.fileno()).st_size, validate_crcs=True)
        try:
            dropped: DroppedChunk | None = None  # the last dropped chunk, whose message indexes follow it
            for at, opcode, obj in walker:
                if out.data_end:
                    continue  # summary section: indexes and repeats, rebuilt by the writer
                # `rec.parse` gives one `mcap.records` class per opcode (AttachmentRef for attachments)
                if isinstance(obj, MessageIndex) and dropped is not None:
                    dropped.messages = (dropped.messages or 0) + len(obj.records)
                    continue
                dropped = None
                if isinstance(obj, Header):
                    out.header_profile = obj.profile
                elif isinstance(obj, Schema):
                    copier.schema(obj)
                elif isinstance(obj, Channel):
                    copier.channel(obj, at)
                elif isinstance(obj, Message):
                    r = rec.message(obj.channel_id, obj.sequence, obj.log_time, obj.publish_time, obj.data)
                    copier.messages(r, np.zeros(1, dtype=np.int64), at)
                elif isinstance(obj, Chunk):
                    try:
                        opened = walker.open_chunk(obj, at)
                    except WalkError as exc:
                        if not skip_bad_chunks:
                            raise
                        dropped = DroppedChunk(offset=at, bytes=walker.pos - at, reason=exc.reason)
                        out.skipped.append(dropped)
                        walker.damaged = True
                        continue
                    try:
                        copier.chunk(*opened, at)
                    except WalkError as exc:  # malformed records inside a chunk whose CRC held (or had none)
                        if not skip_bad_chunks:
                            raise
                        raise WalkError(f"{exc.reason} (after part of its chunk was copied)", exc.offset) from None
                elif isinstance(obj, AttachmentRef):
                    writer.add_attachment_stream(obj.name, obj.media_type, copy_range(side, obj.data_offset, obj.size), obj.size, obj.log_time, obj.create_time)
                    out.attachments += 1
                elif isinstance(obj, Metadata):
                    writer.add_metadata(obj.name, obj.metadata)
                    out.metadata += 1
                elif opcode == Opcode.DATA_END:
                    out.data_end = True
        except WalkError as exc:
            if not stop_at_error:
                raise
            out.error = exc
    return out
