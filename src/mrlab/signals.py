"""A run's samples as columns: the pure data model shared by ingest, validation, the
simulator and replay. SI units throughout; signal names follow `schemas/topics.toml`
(prefix + quantity, e.g. `slave_q1` in m, `line1` in Pa, `imu_theta` in rad).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mrlab.schemas import registry


@dataclass
class TopicFrame:
    """Samples of one topic: times (ns since the run's clock epoch... see `RunSignals`)
    and one float64 column per message field (field names with unit suffix)."""

    t_ns: np.ndarray
    columns: dict[str, np.ndarray]

    def __post_init__(self) -> None:
        self.t_ns = np.asarray(self.t_ns, dtype=np.int64)
        n = self.t_ns.shape[0]
        for k, v in self.columns.items():
            if np.shape(v)[0] != n:
                raise ValueError(f"column {k!r} has {np.shape(v)[0]} samples, time has {n}")

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])


@dataclass
class RunSignals:
    """All sample topics of a run. `t0_ns` is the run's clock epoch (Unix ns of t = 0);
    `t_s` of a signal is seconds since that epoch."""

    topics: dict[str, TopicFrame] = field(default_factory=dict)
    t0_ns: int = 0
    events: list[dict[str, Any]] = field(default_factory=list)
    metadata: dict[str, str] = field(default_factory=dict)
    # non-columnar evidence a check may need, e.g. {"scan_analysis": scan.ScanAnalysis}
    attachments: dict[str, object] = field(default_factory=dict)

    def has(self, signal: str) -> bool:
        hit = registry().signals.get(signal)
        return hit is not None and hit[0].topic in self.topics and hit[1].name in self.topics[hit[0].topic].columns

    def signal(self, signal: str) -> tuple[np.ndarray, np.ndarray]:
        """(t_s, values) of one signal by flat name, e.g. `signal('slave_q1')`."""
        hit = registry().signals.get(signal)
        if hit is None:
            raise KeyError(f"unknown signal {signal!r}")
        spec, f = hit
        frame = self.topics.get(spec.topic)
        if frame is None or f.name not in frame.columns:
            raise KeyError(f"run has no signal {signal!r} (topic {spec.topic}, field {f.name})")
        return (frame.t_ns - self.t0_ns) / 1e9, frame.columns[f.name]

    def signals(self) -> Iterator[str]:
        """Flat names of every signal present."""
        for name, (spec, f) in registry().signals.items():
            frame = self.topics.get(spec.topic)
            if frame is not None and f.name in frame.columns:
                yield name

    @classmethod
    def from_flat(
        cls,
        t_s: np.ndarray,
        values: Mapping[str, np.ndarray],
        *,
        t0_ns: int = 0,
        metadata: Mapping[str, str] | None = None,
    ) -> RunSignals:
        """Build from one time base and flat signal columns (SI), as a CSV or the
        simulator gives them."""
        reg = registry()
        t_ns = t0_ns + np.round(np.asarray(t_s, dtype=np.float64) * 1e9).astype(np.int64)
        topics: dict[str, TopicFrame] = {}
        for name, arr in values.items():
            hit = reg.signals.get(name)
            if hit is None:
                raise KeyError(f"unknown signal {name!r}")
            spec, f = hit
            frame = topics.setdefault(spec.topic, TopicFrame(t_ns, {}))
            frame.columns[f.name] = np.asarray(arr, dtype=np.float64)
        return cls(topics=topics, t0_ns=t0_ns, metadata=dict(metadata or {}))
