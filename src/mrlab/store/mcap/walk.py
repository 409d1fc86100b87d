"""Sequential, validating MCAP record walk: the one place that goes through a file from its
magic to its footer. `check`, `recover`, `rewrite` and index-less reads stand on it.

Every problem becomes a `WalkError(reason, offset)` naming the byte where it starts, so a
caller can keep what came before (recovery) or report it (check). Attachment data is
never loaded: it is CRC-checked in pieces and handed on as an `AttachmentRef`.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from typing import BinaryIO

import numpy as np
from mcap.opcode import Opcode
from mcap.records import DataEnd, Footer

from mrlab.store.mcap import records as rec

_PIECE = 1 << 20
_PREFIX = struct.Struct("<BQ")


class WalkError(Exception):
    """A file problem at byte `offset`; `reason` says what, in words."""

    def __init__(self, reason: str, offset: int) -> None:
        super().__init__(reason)
        self.reason = reason
        self.offset = offset


@dataclass(frozen=True)
class AttachmentRef:
    """An Attachment record whose data stays in the file (`data_offset`, `size`)."""

    offset: int
    length: int
    data_offset: int
    size: int
    log_time: int
    create_time: int
    name: str
    media_type: str


def decompress(compression: str, data: bytes | memoryview, size: int) -> bytes:
    """A chunk's records; ValueError on an unknown codec or a size mismatch."""
    if compression == "":
        out = bytes(data)
    elif compression == "zstd":
        import zstandard  # deferred: start-up time (issue 19), loads zstandard only when used

        try:
            out = zstandard.ZstdDecompressor().decompress(data, max_output_size=max(size, 1))
        except (zstandard.ZstdError, OverflowError) as exc:  # a garbled size past ssize_t overflows
            raise ValueError(f"zstd: {exc}") from None
    elif compression == "lz4":
        import lz4.frame  # deferred: start-up time (issue 19), loads lz4 only when used

        try:
            out = lz4.frame.decompress(bytes(data))
        except RuntimeError as exc:
            raise ValueError(f"lz4: {exc}") from None
    else:
        raise ValueError(f"unsupported chunk compression {compression!r}")
    if len(out) != size:
        raise ValueError(f"decompressed to {len(out)} bytes, header says {size}")
    return out


class RecordWalker:
    """Iterates (offset, opcode, record) over the top-level records of an MCAP stream.

    Chunks come out as `mcap.records.Chunk` (open them with `open_chunk`), attachments as
    `AttachmentRef`, unknown opcodes as None. With `validate_crcs`, attachment CRCs and
    the DataEnd data-section CRC are checked (chunk CRCs in `open_chunk`).
    """

    def __init__(self, f: BinaryIO, size: int, *, validate_crcs: bool = True) -> None:
        self.f = f
        self.size = size
        self.validate = validate_crcs
        self.pos = 0
        self.crc = 0
        self.footer: Footer | None = None
        self.damaged = False  # set by a caller that skipped a bad chunk: the data CRC cannot match

    def _read(self, n: int) -> bytes:
        data = self.f.read(n)
        self.crc = zlib.crc32(data, self.crc)
        return data

    def __iter__(self) -> Iterator[tuple[int, int, object]]:
        self.f.seek(0)
        magic = self._read(8)
        if magic != rec.MAGIC:
            raise WalkError(f"bad magic: file starts with {magic!r}, not an MCAP file", 0)
        self.pos = 8
        while True:
            at = self.pos
            crc_before = self.crc
            prefix = self._read(rec.RECORD_PREFIX)
            if not prefix:
                raise WalkError(f"truncated: file ends at byte {at} with no DataEnd/Footer", at)
            if len(prefix) < rec.RECORD_PREFIX:
                raise WalkError(f"truncated record at byte {at}: {len(prefix)} of 9 prefix bytes", at)
            opcode, length = _PREFIX.unpack(prefix)
            left = self.size - at - rec.RECORD_PREFIX
            if length > left:
                raise WalkError(f"truncated {rec.opcode_name(opcode)} record at byte {at}: length {length}, {left} bytes left", at)
            obj: object  # an AttachmentRef, or the record's `mcap.records` dataclass (None: unknown opcode)
            if opcode == Opcode.ATTACHMENT:
                obj = self._attachment(at, length)
            else:
                body = self._read(length)
                try:
                    obj = rec.parse(opcode, body)
                except rec.RecordError as exc:
                    raise WalkError(f"bad {rec.opcode_name(opcode)} record at byte {at}: {exc}", at) from None
            self.pos = at + rec.RECORD_PREFIX + length
            if (opcode == Opcode.DATA_END and isinstance(obj, DataEnd) and self.validate and not self.damaged
                    and obj.data_section_crc not in (0, crc_before)):
                raise WalkError(
                    f"data section CRC mismatch at byte {at}: DataEnd says {obj.data_section_crc}, bytes give {crc_before}", at
                )
            if opcode == Opcode.FOOTER and isinstance(obj, Footer):
                self.footer = obj
                end = self.f.read(8)
                if end != rec.MAGIC:
                    raise WalkError(f"bad end magic at byte {self.pos}: {end!r}", self.pos)
                yield at, opcode, obj
                return
            yield at, opcode, obj

    def _attachment(self, at: int, length: int) -> AttachmentRef:
        head = self._read(min(length, 1 << 16))
        c = rec.Cursor(head)
        what = f"Attachment record at byte {at}"
        try:
            log, create = c.u64("log_time"), c.u64("create_time")
            name, media = c.string("name"), c.string("media_type")
            size = c.u64("data length")
        except rec.RecordError as exc:
            raise WalkError(f"bad {what}: {exc}", at) from None
        data_offset = at + rec.RECORD_PREFIX + c.pos
        if c.pos + size + 4 > length:
            raise WalkError(f"bad {what}: data length {size} runs past the record ({length} bytes)", at)
        crc = zlib.crc32(head[: c.pos])  # the CRC covers the body before it
        region_end = c.pos + size + 4  # data and CRC, in body offsets
        tail = bytearray(head[c.pos : region_end])
        need = region_end - max(len(head), c.pos)
        while True:  # stream the rest of the data, keeping only the last 4 bytes in hand
            if len(tail) > 4:
                crc = zlib.crc32(memoryview(tail)[:-4], crc)
                del tail[:-4]
            if need <= 0:
                break
            piece = self._read(min(need, _PIECE))
            if not piece:
                raise WalkError(f"truncated {what}", at)
            need -= len(piece)
            tail += piece
        stored = int.from_bytes(tail[:4], "little")
        self._read_skip(length - max(len(head), region_end))
        if self.validate and stored != 0 and stored != crc:
            raise WalkError(f"attachment CRC mismatch in {what} ({name!r}): stored {stored}, data gives {crc}", at)
        return AttachmentRef(at, rec.RECORD_PREFIX + length, data_offset, size, log, create, name, media)

    def _read_skip(self, n: int) -> None:
        while n > 0:
            piece = self._read(min(n, _PIECE))
            if not piece:
                return
            n -= len(piece)

    def open_chunk(self, chunk, at: int) -> tuple[bytes, np.ndarray, np.ndarray]:
        """Decompress a chunk and locate its records: (records, offsets, opcodes)."""
        try:
            buf = decompress(chunk.compression, chunk.data, chunk.uncompressed_size)
        except ValueError as exc:
            raise WalkError(f"bad Chunk at byte {at}: {exc}", at) from None
        if self.validate and chunk.uncompressed_crc != 0:
            got = zlib.crc32(buf)
            if got != chunk.uncompressed_crc:
                raise WalkError(f"chunk CRC mismatch at byte {at}: stored {chunk.uncompressed_crc}, records give {got}", at)
        try:
            offs, ops = rec.message_offsets(buf)
        except rec.RecordError as exc:
            raise WalkError(f"bad Chunk at byte {at}: {exc}", at) from None
        return buf, offs, ops


def copy_range(f: BinaryIO, offset: int, size: int) -> Iterator[bytes]:
    """Pieces of `size` bytes of `f` from `offset` (attachment data, streamed)."""
    f.seek(offset)
    while size > 0:
        piece = f.read(min(size, _PIECE))
        if not piece:
            raise ValueError(f"file ends before byte {offset + size}")
        size -= len(piece)
        yield piece
