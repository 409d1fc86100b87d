"""Load a run MCAP as RunSignals with only the fields the source really had.

Sample fields are proto3 `optional`: a field the source lacked is absent from the
messages. Run files written before that carried every field (a CSV with `slave_q1_mm`
alone had q2 and z as 0); the ingest also records the fields present per topic in the
`mrlab.run` metadata (`fields:<topic>` = comma list), and `load_run` drops the others."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, overload

from mrlab import topic_names
from mrlab.schemas import registry
from mrlab.signals import RunSignals
from mrlab.store.mcap.foxglove import log_bytes
from mrlab.store.mcap.reader import iter_blocks, read_run
from mrlab.store.mcap.writer import RunMcapWriter

if TYPE_CHECKING:
    from mrlab.store.mcap.writer import RunMcapWriter

FIELDS_KEY = "fields:"


@overload
def verdicts_sidecar(mcap: str) -> str: ...
@overload
def verdicts_sidecar(mcap: Path) -> Path: ...
def verdicts_sidecar(mcap: str | Path) -> str | Path:
    """Where the validation sidecar of a run file lives (`runs/<id>.verdicts.mcap` beside
    `runs/<id>.mcap`), as a store key or a path like `mcap`."""
    if isinstance(mcap, Path):
        return mcap.with_name(mcap.name.removesuffix(".mcap") + ".verdicts.mcap")
    return mcap.removesuffix(".mcap") + ".verdicts.mcap"


def prune(run: RunSignals) -> RunSignals:
    """Drop columns that the `fields:<topic>` metadata says were not in the source."""
    for topic, frame in run.topics.items():
        listed = run.metadata.get(FIELDS_KEY + topic)
        if listed is None:
            continue
        keep = set(listed.split(",")) if listed else set()
        for name in list(frame.columns):
            if name not in keep:
                del frame.columns[name]
    run.topics = {t: f for t, f in run.topics.items() if f.columns}
    return run


def load_run(path: Path, *, topics=None, start_ns: int | None = None, end_ns: int | None = None) -> RunSignals:
    """The run's sample topics, events and metadata, pruned to the fields present."""
    return prune(read_run(path, topics=topics, start_ns=start_ns, end_ns=end_ns))


def iter_run_blocks(path: Path, *, block_ns: int = 10_000_000_000):
    """Bounded-memory blocks of the run, each pruned like `load_run`."""
    for block in iter_blocks(path, block_ns=block_ns):
        yield prune(block)


EVENT_MESSAGES = {topic_names.EVENTS: "foxglove.Log", topic_names.VALIDATION_VERDICTS: "mrlab.Verdict"}


def event_bytes(topic: str, ev: dict) -> bytes:
    """An event dict as the message of its topic: foxglove.Log on /events, mrlab.Verdict
    on /validation/verdicts."""

    if topic == topic_names.EVENTS:
        return log_bytes(int(ev["t_ns"]), ev)
    cls = registry().message_class(EVENT_MESSAGES[topic])
    known = {f.name for f in cls.DESCRIPTOR.fields}
    return cls(**{k: v for k, v in ev.items() if k in known}).SerializeToString()


# Chunk compression of the run files written here (simulated runs and twins): zstd at
# level 1. Measured on the simulated 182 s chirp (benchmarks/bench_sim.py, paired): level 1
# takes ~25 % less CPU than level 3 for a file 0.5 % larger (43.7 vs 43.5 MB); lz4 is
# cheaper still but 20 % larger (52 MB). The level is the compressor's choice only: the
# frames are plain zstd, read by Foxglove, the mcap library and store.mcap.walk alike.
RUN_COMPRESSION = "zstd"
RUN_COMPRESSION_LEVEL = 1


def write_run(run: RunSignals, fileobj, *, metadata: dict[str, str] | None = None, threads: int = 2,
              compression: str = RUN_COMPRESSION, compression_level: int = RUN_COMPRESSION_LEVEL) -> RunMcapWriter:
    """Write a run's sample topics, its events (/events, /validation/verdicts, each in the
    chunk of its time) and the `mrlab.run` metadata (with the fields present per topic);
    returns the finished `RunMcapWriter` (its `summary()` is the file's)."""

    writer = RunMcapWriter(fileobj, threads=threads, compression=compression, compression_level=compression_level)
    for topic in run.topics:
        writer.register_topic(topic)
    for ev in sorted(run.events, key=lambda e: e["t_ns"]):
        topic = ev.get("topic", topic_names.EVENTS)
        writer.queue_message(writer.register_topic(topic), int(ev["t_ns"]), event_bytes(topic, ev))
    writer.write_frames(run.topics)
    meta = {**run.metadata, **(metadata or {}), "clock_epoch_ns": str(run.t0_ns)}
    meta.update({FIELDS_KEY + t: ",".join(sorted(f.columns)) for t, f in run.topics.items()})
    writer.add_metadata("mrlab.run", meta)
    writer.finish()
    return writer


def shift_time(run: RunSignals, t0_ns: int) -> RunSignals:
    """The same run placed at clock epoch `t0_ns` (simulated runs start at 0)."""
    delta = t0_ns - run.t0_ns
    for frame in run.topics.values():
        frame.t_ns = frame.t_ns + delta
    for ev in run.events:
        ev["t_ns"] = int(ev["t_ns"]) + delta
    run.t0_ns = t0_ns
    return run
