"""Reading run MCAP files through their indexes: the summary (channels, counts, times,
metadata, attachments) and windowed topic reads that touch only the chunks overlapping
[start_ns, end_ns), locate one channel's records by the chunk's message index and decode
fixed layouts for all of them at once with numpy.

Files without chunk or message indexes are read with a sequential scan; files without
a summary (unfinished) can still be read (`read_topic`...) but `read_summary` rejects them.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator

import numpy as np

from mrlab import topic_names
from mrlab.errors import CorruptMcap
from mrlab.signals import RunSignals, TopicFrame
from mrlab.store.mcap.decode import _Decoders, _frames, _records_to_arrays, _repeated, _topic_frame
from mrlab.store.mcap.foxglove import event_from_log
from mrlab.store.mcap.mcapfile import McapFile
from mrlab.store.mcap.summary import AttachmentInfo, ChannelInfo, McapSummary

__all__ = [
    "AttachmentInfo",
    "ChannelInfo",
    "EVENT_TOPICS",
    "McapFile",
    "McapSummary",
    "iter_blocks",
    "read_raw_messages",
    "read_run",
    "read_summary",
    "read_topic",
]

EVENT_TOPICS = (topic_names.EVENTS, topic_names.VALIDATION_VERDICTS)


def read_summary(path: str | os.PathLike) -> McapSummary:
    """The file's summary: channels (topic, schema, encoding, count, first/last log time),
    metadata records, attachments, statistics. CorruptMcap if it has no valid summary."""
    with McapFile(path) as mf:
        return mf.summary


def read_topic(path: str | os.PathLike, topic: str, start_ns: int | None = None, end_ns: int | None = None) -> TopicFrame:
    """Samples of one topic in the half-open window [start_ns, end_ns) of log time.

    Fixed-layout registry messages decode with numpy; other protobuf messages (rig files'
    own layouts, events) one by one into columns (numbers as float64, strings as objects).
    NotFound if the topic is not in the file."""
    with McapFile(path, require_summary=False, channel_times=False) as mf:
        return _topic_frame(mf, _Decoders(mf), topic, start_ns, end_ns)


def message_dict(msg) -> dict:
    """Every field of a protobuf message as plain Python values (NaN stays a float,
    64-bit integers stay ints, repeated fields are lists), unlike JSON-style MessageToDict."""
    out: dict[str, object] = {}
    for fd in msg.DESCRIPTOR.fields:
        value = getattr(msg, fd.name)
        if _repeated(fd):
            out[fd.name] = [message_dict(v) if fd.message_type is not None else v for v in value]
        elif fd.message_type is not None:
            out[fd.name] = message_dict(value)
        else:
            out[fd.name] = value
    return out


def _events(mf: McapFile, dec: _Decoders, start_ns, end_ns) -> list[dict]:
    events = []
    for topic in EVENT_TOPICS:
        for info in mf.summary.channels_on(topic):
            cls = dec.cls(info)
            t, payload, msgs = _records_to_arrays(mf.gather([info.id], start_ns, end_ns)[info.id], None)
            for ti, m in zip(t.tolist(), msgs or []):
                try:
                    msg = cls.FromString(m)
                    d = event_from_log(msg) if info.schema_name == "foxglove.Log" else message_dict(msg)
                except Exception as exc:  # protobuf DecodeError: name the record, keep the cause
                    raise CorruptMcap(f"{topic} message at log time {ti} does not decode as {info.schema_name}: {exc}", file=mf.path.name) from exc
                d["topic"] = topic
                d["t_ns"] = ti
                events.append(d)
    events.sort(key=lambda e: e["t_ns"])
    return events


def _sample_topics(mf: McapFile, dec: _Decoders, topics: Iterable[str] | None) -> list[str]:
    if topics is None:
        return [t for t in mf.summary.topics if t not in EVENT_TOPICS and any((spec := dec.spec(i)) is not None and spec.fixed for i in mf.summary.channels_on(t))]
    topics = list(topics)
    for t in topics:
        mf.summary.channel(t)
    return topics


def read_run(path: str | os.PathLike, topics: Iterable[str] | None = None, start_ns: int | None = None, end_ns: int | None = None) -> RunSignals:
    """A run's sample topics (default: every fixed-layout registry topic in the file),
    events from /events (foxglove.Log, or mrlab.Event in older files) and
    /validation/verdicts as dicts (with `topic` and `t_ns`), and
    the merged metadata; `t0_ns` from the `clock_epoch_ns` metadata key (else 0)."""
    with McapFile(path, require_summary=False, channel_times=False) as mf:
        dec = _Decoders(mf)
        return _run_block(mf, dec, _sample_topics(mf, dec, topics), start_ns, end_ns)


def _run_block(mf: McapFile, dec: _Decoders, topics: list[str], start_ns, end_ns) -> RunSignals:
    frames = _frames(mf, dec, {t: mf.summary.channels_on(t) for t in topics}, start_ns, end_ns)
    meta = mf.summary.metadata_dict
    try:
        t0 = int(meta.get("clock_epoch_ns", 0))
    except ValueError:
        raise CorruptMcap(f"metadata clock_epoch_ns is not an integer: {meta['clock_epoch_ns']!r}", file=mf.path.name) from None
    return RunSignals(topics=frames, t0_ns=t0, events=_events(mf, dec, start_ns, end_ns), metadata=meta)


def iter_blocks(
    path: str | os.PathLike,
    topics: Iterable[str] | None = None,
    start_ns: int | None = None,
    end_ns: int | None = None,
    *,
    block_ns: int = 10_000_000_000,
) -> Iterator[RunSignals]:
    """The run in consecutive windows of `block_ns` (default 10 s) of log time, each a
    `RunSignals` over [a, a + block_ns): memory stays bounded by the block, whatever the
    run's length. Empty windows are skipped."""
    if block_ns <= 0:
        raise ValueError(f"block_ns must be positive, got {block_ns}")
    with McapFile(path, require_summary=False, channel_times=False) as mf:
        dec = _Decoders(mf)
        names = _sample_topics(mf, dec, topics)
        span = mf.time_range()
        if span is None:
            return
        first, last = span
        lo = max(first, start_ns or 0)
        hi = last + 1 if end_ns is None else min(last + 1, int(end_ns))
        a = lo
        while a < hi:
            b = min(a + block_ns, hi)
            block = _run_block(mf, dec, names, a, b)
            if any(len(f) for f in block.topics.values()) or block.events:
                yield block
            a = b


def read_raw_messages(path: str | os.PathLike, topic: str, start_ns: int | None = None, end_ns: int | None = None) -> Iterator[tuple[int, bytes]]:
    """(log_time_ns, data) of every message on `topic` in [start_ns, end_ns), any
    encoding (passthrough channels). Streams one chunk at a time; log-time order within
    each chunk, and overall for files whose chunks do not overlap in time (run files)."""
    with McapFile(path, require_summary=False, channel_times=False) as mf:
        ids = [i.id for i in mf.summary.channels_on(topic)]
        if not ids:
            mf.summary.channel(topic)
        for _, part in mf.iter_gather(ids, start_ns, end_ns):
            t, _, msgs = _records_to_arrays([part], None)
            for i in np.argsort(t, kind="stable").tolist():
                yield int(t[i]), msgs[i]
