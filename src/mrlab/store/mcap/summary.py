"""What an MCAP file holds, as its summary section tells it: channels (topic, schema,
count, first/last log time), metadata records, attachments, statistics, chunk indexes."""

from __future__ import annotations

from dataclasses import dataclass, field

from mcap.records import ChunkIndex, Schema, Statistics

from mrlab.errors import NotFound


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
