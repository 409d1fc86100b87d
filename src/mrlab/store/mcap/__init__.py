"""MCAP run files: a vectorised streaming writer, indexed windowed reads, integrity
checks and recovery, and rewriting of rig-written MCAP into run files."""

from typing import TYPE_CHECKING

from mrlab.lazy import exports

# lazy (mrlab.lazy): a reader of summaries does not load the writer, copy and recovery
_EXPORTS = {
    "CopyReport": "copy", "rewrite": "copy", "RecoveryReport": "recover", "check": "recover", "recover": "recover",
    "RunMcapWriter": "writer", **{n: "reader" for n in (
        "AttachmentInfo", "ChannelInfo", "McapFile", "McapSummary", "iter_blocks", "read_raw_messages", "read_run",
        "read_summary", "read_topic")},
}
__getattr__, __dir__ = exports(__name__, _EXPORTS)

if TYPE_CHECKING:
    from mrlab.store.mcap.copy import CopyReport, rewrite
    from mrlab.store.mcap.reader import (
        AttachmentInfo,
        ChannelInfo,
        McapFile,
        McapSummary,
        iter_blocks,
        read_raw_messages,
        read_run,
        read_summary,
        read_topic,
    )
    from mrlab.store.mcap.recover import RecoveryReport, check, recover
    from mrlab.store.mcap.writer import RunMcapWriter

__all__ = [
    "AttachmentInfo",
    "ChannelInfo",
    "CopyReport",
    "McapFile",
    "McapSummary",
    "RecoveryReport",
    "RunMcapWriter",
    "check",
    "iter_blocks",
    "read_raw_messages",
    "read_run",
    "read_summary",
    "read_topic",
    "recover",
    "rewrite",
]
