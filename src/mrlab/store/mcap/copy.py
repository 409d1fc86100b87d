"""Rewrite a rig-written MCAP into an mrlab run MCAP: every schema, channel, message
(original log/publish times and sequence), attachment and metadata record is copied;
channels on registry topics are checked against the registry (message name and
encoding), and mismatches are reported for the caller to decide on."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from mrlab.errors import CorruptMcap
from mrlab.schemas import registry
from mrlab.store.mcap.transfer import transfer
from mrlab.store.mcap.walk import WalkError
from mrlab.store.mcap.writer import RunMcapWriter


@dataclass
class CopyReport:
    """What `rewrite` copied. `channel_map`: source channel id -> id in the new file;
    `problems`: registry mismatches, one sentence each (empty when all conform);
    `unknown_topics`: topics not in the registry, kept as they are."""

    messages: int
    channels: int
    schemas: int
    attachments: int
    metadata: int
    channel_map: dict[int, int]
    topics: list[str]
    unknown_topics: list[str]
    problems: list[str] = field(default_factory=list)


def rewrite(src_path: str | os.PathLike, writer: RunMcapWriter, *, registry_check: bool = True) -> CopyReport:
    """Copy `src_path` into `writer` (which the caller then finishes). CorruptMcap, naming
    the byte and reason, if the source is damaged: the writer then holds a partial copy
    and must be discarded."""
    path = Path(src_path)
    try:
        t = transfer(path, writer, stop_at_error=False)
    except WalkError as exc:
        raise CorruptMcap(exc.reason, file=path.name) from None
    if not t.data_end:
        raise CorruptMcap("no DataEnd record: the file is not complete", file=path.name)
    reg = registry()
    problems = []
    unknown = []
    for c in t.channels.values():
        spec = reg.topics.get(c.topic)
        if spec is None:
            unknown.append(c.topic)
            continue
        if not registry_check:
            continue
        schema = t.schemas.get(c.schema_id)
        name = schema.name if schema else ""
        enc = schema.encoding if schema else ""
        if c.message_encoding != "protobuf" or enc != "protobuf" or name != spec.message:
            problems.append(
                f"channel {c.id} on {c.topic}: message encoding {c.message_encoding!r}, schema {name!r} ({enc or 'no schema'}); "
                f"the registry expects {spec.message} (protobuf)"
            )
    return CopyReport(
        messages=t.messages,
        channels=len(t.channels),
        schemas=len(t.schemas),
        attachments=t.attachments,
        metadata=t.metadata,
        channel_map=dict(t.channel_map),
        topics=sorted({c.topic for c in t.channels.values()}),
        unknown_topics=sorted(set(unknown)),
        problems=problems,
    )
