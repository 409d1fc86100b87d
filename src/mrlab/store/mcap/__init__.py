"""MCAP run files: a vectorised streaming writer, indexed windowed reads, integrity
checks and recovery, and rewriting of rig-written MCAP into run files."""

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
