"""A run's per-topic figures gathered block by block (pure numpy): what the every-kind
checks (`integrity`, `limits`) need, from the ingest's frames as they are parsed or from
a run read whole, with the same figures either way (block edges change nothing).

Per topic: the sample count, first and last time, the intervals (one float64 per
sample: the median interval and jitter are order statistics of all of them), the
longest interval and where it is; per column: non-finite count, the largest |value| and
its first time, and the flat-top evidence of `analysis.quality.saturation` (extremes,
the runs held there, the counts of the next distinct values). A column that may be
clipped by that evidence (rare: a flat run at an extreme that piles up) needs its whole
series for the noise test; `RunSummary.column` then reads that topic alone.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from mrlab.signals import RunSignals, TopicFrame
from mrlab.validate.analysis.quality import Saturation, saturation
from mrlab.validate.analysis.timebase import ClockStats, clock_from_intervals, true_runs

NEAR = 3  # distinct values next to an extreme that `saturation` compares its pile-up with
_PART = 64  # the largest values a block's top distinct values are looked for in first


def _distinct(x: np.ndarray) -> np.ndarray:
    """The distinct values of a small array, ascending (`np.unique` without its hash
    path, which imports `numpy.ma` on first use: ~25 ms of an ingest's start)."""
    s = np.sort(x)
    return s[np.concatenate(([True], s[1:] != s[:-1]))] if s.size else s


def _top_distinct(v: np.ndarray, k: int, sign: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The k largest distinct values of sign * v (descending) and how often each occurs;
    sign -1 reads the bottom of v without building -v (negation is exact)."""
    if v.size > 4 * _PART:
        if sign > 0:
            part = _distinct(np.partition(v, v.size - _PART)[v.size - _PART :])[::-1]
        else:
            part = -_distinct(np.partition(v, _PART - 1)[:_PART])
        if part.size > k:  # every value above the partition's least is wholly inside it
            top = part[:k]
            return top, np.array([np.count_nonzero(v == sign * x) for x in top], dtype=np.int64)
    u, c = np.unique(v, return_counts=True)
    if sign > 0:
        return u[::-1][:k], c[::-1][:k].astype(np.int64)
    return -u[:k], c[:k].astype(np.int64)


@dataclass
class _Extreme:
    """The top of one column (its negation for the bottom): the largest distinct values
    with their counts and the longest run held at the largest, across blocks."""

    vals: np.ndarray = field(default_factory=lambda: np.empty(0))
    counts: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))
    longest: int = 0
    open_run: int = 0  # run at the level still open at the end of the last block

    def feed(self, v: np.ndarray, sign: float = 1.0) -> None:
        """A block of finite values (of sign * v: -1 feeds the bottom without a copy)."""
        bv, bc = _top_distinct(v, NEAR + 1, sign)
        m = bv[0]
        if not self.vals.size or m > self.vals[0]:
            self.longest = self.open_run = 0  # a new level: runs at the old one do not count
        merged: dict[float, int] = {}  # a handful of values: plain Python beats numpy's set ops here
        for x, c in zip([*self.vals.tolist(), *bv.tolist()], [*self.counts.tolist(), *bc.tolist()], strict=True):
            merged[x] = merged.get(x, 0) + c
        top = sorted(merged, reverse=True)[: NEAR + 1]
        self.vals = np.array(top, dtype=np.float64)
        self.counts = np.array([merged[x] for x in top], dtype=np.int64)
        if m < self.vals[0]:
            self.open_run = 0
            return
        runs = true_runs(v == sign * m)
        lens = runs[:, 1] - runs[:, 0]
        if runs[0, 0] == 0:
            lens[0] += self.open_run
        self.longest = max(self.longest, int(lens.max()))
        self.open_run = int(lens[-1]) if runs[-1, 1] == v.size else 0

    def may_clip(self, level_sign: float, min_run: int, pileup: float) -> bool:
        """Conditions (1), (2) and (4) of `saturation` at this extreme."""
        level = level_sign * self.vals[0]
        if level == 0.0 or self.longest < min_run:
            return False
        near = self.counts[1:]
        n_near = np.mean([int(c) for c in near]) if near.size else 0.0
        return not int(self.counts[0]) < pileup * max(n_near, 1.0)


@dataclass
class ColumnDigest:
    """One column's figures so far (see the module doc)."""

    n: int = 0
    n_nonfinite: int = 0
    n_finite: int = 0
    absmax: float = float("nan")  # NaN until a non-NaN sample
    absmax_t_s: float = float("nan")
    top: _Extreme = field(default_factory=_Extreme)
    bottom: _Extreme = field(default_factory=_Extreme)

    def feed(self, v: np.ndarray, t_s: np.ndarray) -> None:
        self.n += v.size
        fin = np.isfinite(v)
        nf = int(np.count_nonzero(fin))
        self.n_nonfinite += v.size - nf
        a = np.abs(v)
        if v.size and (nf == v.size or not np.all(np.isnan(a))):
            i = int(np.argmax(a) if nf == v.size else np.nanargmax(a))  # all finite: no NaN to skip
            if not a[i] <= self.absmax:  # the first time of the largest (NaN absmax: none yet)
                self.absmax, self.absmax_t_s = float(a[i]), float(t_s[i])
        if nf:
            f = v if nf == v.size else v[fin]
            self.n_finite += nf
            self.top.feed(f)
            self.bottom.feed(f, -1.0)

    def may_clip(self, min_run: int, pileup: float = 10.0) -> bool:
        """Whether `saturation(column, min_run=min_run)` can call it saturated: False
        means it cannot (identical to its answer); True needs the whole column."""
        if self.n_finite < min_run or self.top.vals[0] == -self.bottom.vals[0]:
            return False
        return self.top.may_clip(1.0, min_run, pileup) or self.bottom.may_clip(-1.0, min_run, pileup)


@dataclass
class TopicDigest:
    """One topic's clock figures so far; its columns in `columns`."""

    n: int = 0
    start_s: float = float("nan")
    end_s: float = float("nan")
    intervals: list[np.ndarray] = field(default_factory=list)
    max_dt: float = float("nan")
    max_dt_window: tuple[float, float] = (float("nan"), float("nan"))
    columns: dict[str, ColumnDigest] = field(default_factory=dict)

    def feed(self, t_s: np.ndarray, columns: Mapping[str, np.ndarray], *, keep_intervals: bool = True) -> None:
        if not t_s.size:
            for name in columns:
                self.columns.setdefault(name, ColumnDigest())
            return
        tt = t_s if not self.n else np.concatenate(([self.end_s], t_s))
        if self.n == 0:
            self.start_s = float(t_s[0])
        if tt.size > 1:
            dt = np.diff(tt)
            if keep_intervals:
                self.intervals.append(dt)
            i = int(np.argmax(dt))
            if not dt[i] <= self.max_dt:  # the first longest interval (max_dt NaN: none yet)
                self.max_dt, self.max_dt_window = float(dt[i]), (float(tt[i]), float(tt[i + 1]))
        self.n += t_s.size
        self.end_s = float(t_s[-1])
        for name, v in columns.items():
            self.columns.setdefault(name, ColumnDigest()).feed(np.asarray(v, dtype=np.float64), t_s)


@dataclass
class TopicSummary:
    """A topic's figures for the checks: clock, window, columns."""

    n: int
    start_s: float
    end_s: float
    intervals: Callable[[], np.ndarray]  # all intervals, in order (np.diff of the times)
    max_gap_window: tuple[float, float]
    columns: dict[str, ColumnDigest]

    def clock(self, gap_factor: float, intervals: np.ndarray | None = None) -> ClockStats:
        """`clock_stats` of the topic's time column (ValueError as it raises); `intervals`:
        those of `self.intervals()` if the caller has them already."""
        if self.n < 3:
            raise ValueError(f"t_s needs at least 3 samples, got {self.n}")
        dt = self.intervals() if intervals is None else intervals
        return clock_from_intervals(dt, self.start_s, self.end_s, gap_factor=gap_factor)


@dataclass
class RunSummary:
    """Every sample topic's figures (`TopicSummary`, by topic) and how to get a topic's
    whole series when a figure needs it (`column`)."""

    topics: dict[str, TopicSummary]
    load_topic: Callable[[str], TopicFrame]

    def signals(self) -> frozenset[tuple[str, str]]:
        """(topic, field) of every column present."""
        return frozenset((t, c) for t, s in self.topics.items() for c in s.columns)

    def saturation(self, topic: str, column: str, min_run: int) -> Saturation:
        """`analysis.saturation` of one column: from the digest when it cannot be clipped,
        else on the whole column."""
        if not self.topics[topic].columns[column].may_clip(min_run):
            return Saturation(False, 0.0, float("nan"), 0, float("nan"))
        return saturation(self.load_topic(topic).columns[column], min_run=min_run)


class RunDigest:
    """Feeds blocks of a run (`{topic: TopicFrame}`, time-ordered per topic) into the
    per-topic figures; `keep` names topics whose whole series are kept as well (for the
    checks that need them: see `validate.plan`). `summary()` when the run is complete."""

    def __init__(self, t0_ns: int | None = None, *, keep: Iterable[str] = (),
                 field_order: Callable[[str], list[str]] | None = None, keep_intervals: bool = True):
        self.t0_ns = t0_ns  # set before the first block (the ingest knows it from the first)
        self.keep = frozenset(keep)
        self.metadata: dict[str, str] = {}  # the run's metadata record, when the writer of the blocks knows it
        self._keep_intervals = keep_intervals
        self._order = field_order
        self._topics: dict[str, TopicDigest] = {}
        self._kept: dict[str, list[TopicFrame]] = {}

    def feed(self, frames: Mapping[str, TopicFrame]) -> None:
        if self.t0_ns is None:
            raise ValueError("RunDigest.t0_ns must be set before the first block")
        for topic, frame in frames.items():
            t_s = (np.asarray(frame.t_ns, dtype=np.int64) - self.t0_ns) / 1e9
            self._topics.setdefault(topic, TopicDigest()).feed(t_s, frame.columns, keep_intervals=self._keep_intervals)
            if topic in self.keep:
                self._kept.setdefault(topic, []).append(frame)

    def kept(self) -> dict[str, TopicFrame]:
        """The kept topics joined (each topic's pieces released as it is joined)."""
        out = {}
        for topic in list(self._kept):
            pieces = self._kept.pop(topic)
            names = self._names(topic, pieces[0].columns)
            t = np.concatenate([p.t_ns for p in pieces])
            out[topic] = TopicFrame(t, {k: np.concatenate([p.columns[k] for p in pieces]) for k in names})
        return out

    def _names(self, topic: str, cols: Iterable[str]) -> list[str]:
        have = list(cols)
        if self._order is None:
            return have
        order = self._order(topic)
        return sorted(have, key=lambda c: order.index(c) if c in order else len(order))

    def summary(self, load_topic: Callable[[str], TopicFrame],
                intervals: Callable[[str], np.ndarray] | None = None) -> RunSummary:
        """The figures of every topic fed (intervals joined, the pieces dropped);
        `intervals(topic)` instead when they were not kept."""
        topics = {}
        for name, d in sorted(self._topics.items()):
            if intervals is None:
                dt = np.concatenate(d.intervals) if d.intervals else np.empty(0)
                d.intervals = []
                get = (lambda a: lambda: a)(dt)
            else:
                get = (lambda t: lambda: intervals(t))(name)
            cols = {k: d.columns[k] for k in self._names(name, d.columns)}
            topics[name] = TopicSummary(d.n, d.start_s, d.end_s, get, d.max_dt_window, cols)
        return RunSummary(topics, load_topic)


class NotKept(LookupError):
    """A check read the whole series of a topic the streamed validation did not keep
    (its CheckDef does not declare the signal); the validator then reads the run."""


def summarize(run: RunSignals) -> RunSummary:
    """The summary of a run held whole (each topic one block; its columns at hand; the
    intervals recomputed from its times when a check asks, never held for all topics)."""
    digest = RunDigest(run.t0_ns, keep_intervals=False)
    digest.feed(run.topics)

    def intervals(topic: str) -> np.ndarray:
        return np.diff((run.topics[topic].t_ns - run.t0_ns) / 1e9)

    return digest.summary(lambda topic: run.topics[topic], intervals)
