"""Replay test helpers: runs with known signals, their MCAP files, and readers of .rrd
files through Rerun's own tooling (the SDK's RrdReader and the `rerun rrd` CLI)."""

from __future__ import annotations

import os
import subprocess
from collections import Counter
from pathlib import Path

import numpy as np

os.environ["RERUN_ANALYTICS"] = "0"  # no banner, no analytics from the rerun binary

from mrlab.signals import RunSignals

RATE_HZ = 1000.0
T0_NS = 1_700_000_000_000_000_000


def staircase_signals(duration_s: float = 12.0, rate_hz: float = RATE_HZ, gain: float = 0.95) -> RunSignals:
    """Master 1 mm steps each 0.5 s, slave = gain * master (mm-scale, in m), pressures,
    IMU, controller mode switching to 'digital' at half time."""
    t = np.arange(int(round(duration_s * rate_hz))) / rate_hz
    master = 1e-3 * np.floor(t / 0.5) - 0.01
    return RunSignals.from_flat(
        t,
        {
            "master_q1": master, "slave_q1": gain * master,
            "master_q2": -master, "slave_q2": -gain * master,
            "line1": 1e4 + 1e3 * np.sin(t), "line2": 2e4 + 0 * t, "line3": 0 * t,
            "imu_theta": 0.1 * np.sin(0.3 * t), "imu_phi": 0.3 + 0 * t,
            "ctrl_mode": np.where(t >= duration_s / 2, 1.0, 0.0),
        },
        t0_ns=T0_NS,
        metadata={"kind": "staircase", "clock_epoch_ns": str(T0_NS)},
    )


VERDICTS = [
    {"check_id": "motion_transmission.correlation", "spec_ids": ["A1"], "status": "pass", "value": 0.95,
     "threshold": 0.9, "unit": "1", "margin": 0.05, "window_start_s": 1.0, "window_end_s": 5.0, "reason": ""},
    {"check_id": "motion_transmission.dead_zone", "spec_ids": ["A2"], "status": "fail", "value": 3.1,
     "threshold": 2.5, "unit": "m", "margin": -0.6, "window_start_s": 2.0, "window_end_s": 8.0, "reason": "too wide"},
]
EVENTS = [{"kind": "annotation", "severity": "info", "text": "start of staircase", "duration_s": 0.0, "source": "operator"}]


def with_events(run: RunSignals) -> RunSignals:
    run.events = [dict(v, topic="/validation/verdicts", t_ns=run.t0_ns + int(9e9)) for v in VERDICTS]
    run.events += [dict(e, topic="/events", t_ns=run.t0_ns + int(0.5e9)) for e in EVENTS]
    run.events.sort(key=lambda e: e["t_ns"])
    return run


def write_run_mcap(path: Path, run: RunSignals, *, images=()) -> Path:
    """The run as an mrlab run MCAP (store.mcap writer), events, verdicts and images
    (list of (t_s, pixels, frame_id)) included."""
    from mrlab.scan.summary import raw_image_fields
    from mrlab.schemas import registry
    from mrlab.store.mcap.writer import RunMcapWriter
    from mrlab.store.runfile import event_bytes

    reg = registry()
    with open(path, "wb") as fh:
        w = RunMcapWriter(fh)
        fields = {f"fields:{topic}": ",".join(frame.columns) for topic, frame in run.topics.items()}
        w.add_metadata("mrlab.run", dict(run.metadata, **fields))  # as the ingest records them
        w.write_frames(run.topics)
        for e in run.events:
            topic = e["topic"]
            w.write_message(w.register_topic(topic), e["t_ns"], event_bytes(topic, e))
        img_cls = reg.message_class("foxglove.RawImage")
        for t_s, pixels, frame_id in images:
            msg = img_cls(frame_id=frame_id, **raw_image_fields(pixels))
            w.write_message(w.register_topic("/scanner/image"), run.t0_ns + int(t_s * 1e9), msg.SerializeToString())
        w.finish()
    return path


def rrd_rows(path: Path, *, store: str = "recording") -> tuple[Counter, Counter]:
    """(temporal rows, static rows) per entity path of an .rrd, read by rerun's RrdReader."""
    from rerun.chunk import RrdReader

    reader = RrdReader(str(path))
    entries = reader.recordings() if store == "recording" else reader.blueprints()
    temporal: Counter = Counter()
    static: Counter = Counter()
    for entry in entries:
        for ch in reader.stream(store=entry):
            (static if ch.is_static else temporal)[ch.entity_path] += ch.num_rows
    return temporal, static


def rrd_static(path: Path, entity: str, component: str) -> list:
    """Values of one component of one entity's static chunks."""
    from rerun.chunk import RrdReader

    out = []
    for ch in RrdReader(str(path)).stream():
        if ch.entity_path == entity and ch.is_static:
            rb = ch.to_record_batch()
            if component in rb.schema.names:
                out.extend(rb.column(component).to_pylist())
    return out


def rrd_column(path: Path, entity: str, component: str) -> tuple[np.ndarray, list]:
    """(time in s, values) of one component of one entity (all temporal chunks)."""
    from rerun.chunk import RrdReader

    times, values = [], []
    for ch in RrdReader(str(path)).stream():
        if ch.entity_path != entity or ch.is_static:
            continue
        rb = ch.to_record_batch()
        if component not in rb.schema.names:
            continue
        times.append(rb.column("time").to_numpy().astype("timedelta64[ns]").astype(np.int64) / 1e9)
        values.extend(rb.column(component).to_pylist())
    return (np.concatenate(times) if times else np.zeros(0)), values


def rerun_cli(*args: str) -> subprocess.CompletedProcess:
    from mrlab.replay.viewer import rerun_binary

    return subprocess.run([str(rerun_binary()), *args], capture_output=True, text=True, timeout=120,
                          env=dict(os.environ, RERUN_ANALYTICS="0"))
