"""Integrity check and recovery of MCAP files: interrupted ingests and killed live
sessions. `check` names the first thing wrong; `recover` drops each corrupt chunk (CRC,
decompression, malformed records), keeps every intact record around them and up to the
first break in the record framing (a truncation), and writes a complete, indexed file."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from mcap.opcode import Opcode

from mrlab.errors import CorruptMcap
from mrlab.store.mcap.reader import McapFile
from mrlab.store.mcap.transfer import transfer
from mrlab.store.mcap.walk import RecordWalker, WalkError
from mrlab.store.mcap.writer import RunMcapWriter


@dataclass(frozen=True)
class RecoveryReport:
    """`reason` is None when the source was whole; `bytes_dropped` counts the source bytes
    of dropped chunks plus those from a framing break to the end (a lost summary is
    rebuilt, not lost); `messages_dropped` what the dropped chunks' indexes counted."""

    messages: int
    channels: int
    last_log_time_ns: int | None
    bytes_dropped: int
    reason: str | None
    attachments: int = 0
    metadata: int = 0
    chunks_dropped: int = 0
    messages_dropped: int = 0

    def describe(self) -> str:
        """One sentence for warnings: what was kept and what was dropped."""
        parts = [f"recovered {self.messages} messages"]
        if self.chunks_dropped:
            parts.append(f"dropped {self.chunks_dropped} corrupt chunk(s) holding {self.messages_dropped} messages")
        parts.append(f"{self.bytes_dropped} bytes dropped: {self.reason}")
        return "; ".join(parts)


def check(path: str | os.PathLike, *, require_summary: bool = True) -> None:
    """Raise CorruptMcap(reason, file=...) for bad magic, a truncated record (at byte N),
    a chunk/attachment/data-section/summary CRC mismatch, a missing summary or bad
    indexes; return None for a sound file. Reads the whole file.

    `require_summary=False` accepts a complete file written without a summary section
    (legal MCAP, e.g. from a streaming rig writer); everything else is still checked."""
    p = Path(path)
    with open(p, "rb") as f:
        walker = RecordWalker(f, os.fstat(f.fileno()).st_size, validate_crcs=True)
        try:
            for at, opcode, obj in walker:
                if opcode == Opcode.CHUNK:
                    walker.open_chunk(obj, at)
        except WalkError as exc:
            raise CorruptMcap(exc.reason, file=p.name) from None
    if not require_summary and walker.footer is not None and walker.footer.summary_start == 0:
        return
    with McapFile(p) as mf:  # summary present, CRC, index records where they say
        for ci in mf.summary.chunk_indexes:
            head = mf._pread(ci.chunk_start_offset, 1)
            if head[0] != Opcode.CHUNK:
                raise CorruptMcap(f"chunk index points at byte {ci.chunk_start_offset}, which is not a Chunk", file=p.name)
            for cid in ci.message_index_offsets:
                mf.message_index(ci, cid)


def recover(src: str | os.PathLike, dst: str | os.PathLike, *, compression: str = "zstd") -> RecoveryReport:
    """Write to `dst` a valid indexed MCAP holding everything of `src` before its first
    bad or truncated record. CorruptMcap if not even the magic and header are sound."""
    src, dst = Path(src), Path(dst)
    size = src.stat().st_size
    with open(dst, "wb") as out:
        writer = RunMcapWriter(out, compression=compression)
        t = transfer(src, writer, stop_at_error=True, skip_bad_chunks=True)
        if t.header_profile is None:
            reason = t.error.reason if t.error else "no Header record"
            out.close()
            dst.unlink(missing_ok=True)
            raise CorruptMcap(f"nothing to recover: {reason}", file=src.name)
        writer.finish(fsync=True)
    dropped = sum(c.bytes for c in t.skipped)
    reasons = [c.reason for c in t.skipped[:3]] + (["..."] if len(t.skipped) > 3 else [])
    if t.error is not None:
        dropped += size - t.error.offset
        reasons.append(t.error.reason)
    why = "; ".join(reasons) or None
    return RecoveryReport(
        messages=t.messages,
        channels=len(t.channels),
        last_log_time_ns=t.last_log_time_ns,
        bytes_dropped=dropped,
        reason=why,
        attachments=t.attachments,
        metadata=t.metadata,
        chunks_dropped=len(t.skipped),
        messages_dropped=t.messages_dropped,
    )
