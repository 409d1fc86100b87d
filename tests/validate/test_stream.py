"""Validation from blocks (`validate.stream`): a run's figures gathered block by block
equal those of the run read whole, wherever the block edges fall (a grid and
hypothesis), so the streamed validation's verdicts equal the whole run's; and the
flat-top evidence never clears a column `saturation` would call clipped."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrlab.schemas import registry
from mrlab.signals import RunSignals, TopicFrame
from mrlab.validate import load_spec, validate_run
from mrlab.validate.analysis import clock_stats, saturation
from mrlab.validate.engine import whole_series_topics
from mrlab.validate.stream import ColumnDigest, NotKept, RunDigest, summarize

T0 = 1_700_000_000 * 10**9
SPEC = load_spec(None)


def _run(seed: int = 0, n: int = 3000) -> RunSignals:
    """Actuators at 1 kHz with noise and one column clipped flat at its top (runs across
    any edge), a jittery line-pressure clock with a gap and a NaN, an IMU at 100 Hz, and
    the controller state logged on change."""
    rng = np.random.default_rng(seed)
    t = T0 + np.arange(n, dtype=np.int64) * 1_000_000
    s = np.sin(2 * np.pi * 2.0 * np.arange(n) / 1000)
    clipped = np.minimum(0.01 * s + rng.normal(0, 1e-4, n), 0.008)
    slave = {"q1_m": clipped, "q2_m": 0.005 * s + rng.normal(0, 1e-5, n), "z_m": np.round(0.02 * s, 4)}
    master = {"q1_m": 0.01 * s, "q2_m": np.zeros(n), "z_m": 0.02 * s + rng.normal(0, 1e-5, n)}
    tl = np.cumsum(rng.integers(900_000, 1_100_000, n)).astype(np.int64) + T0
    tl[n // 2 :] += 80_000_000  # an 80 ms gap
    lines = {f"line{i}_pa": 2e5 + 1e4 * s + rng.normal(0, 50, n) for i in (1, 2, 3)}
    lines["line2_pa"][7] = np.nan
    ti = T0 + np.arange(n // 10, dtype=np.int64) * 10_000_000
    si = np.sin(2 * np.pi * 2.0 * np.arange(n // 10) / 100)
    imu = {"theta_rad": 0.05 * si, "phi_rad": 0.02 * si}
    tc = T0 + np.array([0, 5, 900, 2000], dtype=np.int64) * 1_000_000
    ctrl = {"mode": np.array([0.0, 1, 1, 2]), "fault": np.zeros(4)}
    topics = {"/slave/actuators": TopicFrame(t, slave), "/master/human/actuators": TopicFrame(t, master),
              "/lines/pressure": TopicFrame(tl, lines), "/needle/imu": TopicFrame(ti, imu),
              "/controller/state": TopicFrame(tc, ctrl)}
    return RunSignals(topics=topics, t0_ns=T0, metadata={"kind": "free"})


def _norm(x):
    """Verdicts as comparable plain data (NaN equal to NaN, numpy scalars as Python)."""
    if isinstance(x, dict):
        return {k: _norm(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_norm(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return "nan" if math.isnan(x) else float(x)
    if isinstance(x, np.integer):
        return int(x)
    return x


def _verdicts(result) -> list:
    return [_norm(v.__dict__) for v in result.verdicts]


def _blocks(run: RunSignals, edges_s: list[float]):
    """The run cut at the given times (s after t0): one {topic: frame} per block."""
    cuts = [T0 + int(e * 1e9) for e in sorted(edges_s)]
    lo = [None, *cuts]
    hi = [*cuts, None]
    for a, b in zip(lo, hi, strict=True):
        block = {}
        for topic, f in run.topics.items():
            m = np.ones(len(f), dtype=bool)
            if a is not None:
                m &= f.t_ns >= a
            if b is not None:
                m &= f.t_ns < b
            if m.any():
                block[topic] = TopicFrame(f.t_ns[m], {k: v[m] for k, v in f.columns.items()})
        yield block


def _streamed(run: RunSignals, edges_s: list[float]):
    keep = whole_series_topics(SPEC, "free")
    d = RunDigest(run.t0_ns, keep=keep)
    for block in _blocks(run, edges_s):
        d.feed(block)
    kept = RunSignals(topics=d.kept(), t0_ns=run.t0_ns, metadata=dict(run.metadata))
    return kept, d.summary(lambda topic: run.topics[topic])


def _same_figures(run: RunSignals, edges_s: list[float]) -> None:
    whole = summarize(run)
    _, part = _streamed(run, edges_s)
    assert list(part.topics) == list(whole.topics)
    for topic, w in whole.topics.items():
        p = part.topics[topic]
        assert (p.n, p.start_s, p.end_s, p.max_gap_window) == (w.n, w.start_s, w.end_s, w.max_gap_window)
        assert np.array_equal(p.intervals(), w.intervals())
        if w.n >= 3:
            assert p.clock(3.0) == w.clock(3.0) == clock_stats((run.topics[topic].t_ns - T0) / 1e9)
        for k, wc in w.columns.items():
            pc = p.columns[k]
            assert (pc.n, pc.n_nonfinite, pc.n_finite) == (wc.n, wc.n_nonfinite, wc.n_finite)
            assert _norm([pc.absmax, pc.absmax_t_s]) == _norm([wc.absmax, wc.absmax_t_s])
            for side in ("top", "bottom"):
                a, b = getattr(pc, side), getattr(wc, side)
                assert np.array_equal(a.vals, b.vals) and np.array_equal(a.counts, b.counts)
                assert a.longest == b.longest
            assert pc.may_clip(20) == wc.may_clip(20)


EDGE_GRID = [[], [0.0005], [1.0], [0.2385, 0.2395, 0.2405], [i * 0.1 for i in range(1, 30)],
             [i * 0.0013 for i in range(1, 400)]]


@pytest.mark.parametrize("edges", EDGE_GRID, ids=range(len(EDGE_GRID)))
def test_figures_and_verdicts_do_not_depend_on_block_edges(edges):
    run = _run()
    _same_figures(run, edges)
    kept, summary = _streamed(run, edges)
    assert set(kept.topics) == {"/slave/actuators", "/needle/imu"}  # what the free kind's checks read whole
    streamed = validate_run(kept, SPEC, summary=summary)
    whole = validate_run(run, SPEC)
    assert _verdicts(streamed) == _verdicts(whole)
    by_id = {v.check_id: v for v in whole.verdicts}
    assert by_id["integrity.saturation@/slave/actuators"].status == "fail"  # the clipped column is seen
    assert by_id["integrity.max_gap@/lines/pressure"].status == "fail"
    assert by_id["integrity.nonfinite@/lines/pressure"].status == "fail"


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**16), edges=st.lists(st.floats(0.0, 3.1), max_size=12))
def test_random_block_edges(seed, edges):
    run = _run(seed, n=1200)
    _same_figures(run, edges)
    kept, summary = _streamed(run, edges)
    assert _verdicts(validate_run(kept, SPEC, summary=summary)) == _verdicts(validate_run(run, SPEC))


def _columns(rng):
    n = 2000
    s = np.sin(np.linspace(0, 12, n))
    noise = rng.normal(0, 0.01, n)
    yield np.clip(s + noise, -2, 0.9)  # clipped top
    yield np.clip(s + noise, -0.8, 0.9)  # both ends
    yield s + noise  # not clipped
    yield np.round(s, 2)  # quantised smooth: dwells at its peak, no pile-up
    yield np.where(np.arange(n) % 500 < 100, 1.0, s * 0.5)  # held commands, noise-free
    yield np.clip(noise, -1, 0.0)  # flat at 0 (a rest value, never clipping)
    yield np.full(n, 3.0)
    yield np.r_[np.clip(s + noise, -2, 0.9)[:1000], np.full(50, np.nan), np.clip(s + noise, -2, 0.9)[1000:]]


def test_the_flat_top_evidence_never_clears_a_clipped_column():
    rng = np.random.default_rng(3)
    seen = [0, 0]
    for _ in range(6):
        for v in _columns(rng):
            for min_run in (2, 20, 200):
                c = ColumnDigest()
                for piece in np.array_split(v, 7):
                    c.feed(piece, np.zeros(piece.size))
                sat = saturation(v, min_run=min_run).saturated
                assert c.may_clip(min_run) or not sat
                seen[sat] += 1
    assert seen[0] and seen[1]


def test_a_check_reading_an_undeclared_topic_is_refused_not_misjudged():
    from mrlab.validate.checks.base import Context

    run = _run()
    kept, summary = _streamed(run, [1.0])
    ctx = Context(kept, SPEC.groups["limits"], SPEC, "free", summary=summary)
    assert ctx.has("line1") and "/lines/pressure" not in kept.topics
    with pytest.raises(NotKept):
        ctx.sig("line1")


def test_the_kinds_keep_only_what_their_checks_read():
    assert whole_series_topics(SPEC, "free") == {"/slave/actuators", "/needle/imu"}
    assert whole_series_topics(SPEC, "virtual_fixture") is None  # a need named in words: every topic kept
    sig = registry().signals
    assert all(sig[s][0].topic in whole_series_topics(SPEC, "staircase") for s in ("master_q1", "slave_q1"))
