"""The integrity check measures a clock once for topics that share it (a table's time
column): the verdicts are those of measuring every topic, including when two topics have
the same window and count but different intervals (no figure taken from the other)."""

from __future__ import annotations

import numpy as np
import pytest

from mrlab.signals import RunSignals, TopicFrame
from mrlab.validate import load_spec, validate_run
from mrlab.validate.checks import integrity

T0 = 1_700_000_000 * 10**9
SPEC = load_spec(None)


def _run(jitter_b: bool) -> RunSignals:
    rng = np.random.default_rng(3)
    n = 4000
    t = T0 + np.arange(n, dtype=np.int64) * 1_000_000
    tb = t.copy()
    if jitter_b:  # same first and last time and count, other intervals
        tb[1:-1] += rng.integers(-200_000, 200_000, n - 2)
    s = np.sin(np.arange(n) / 100)
    act = {"q1_m": 0.01 * s, "q2_m": 0.005 * s + rng.normal(0, 1e-5, n), "z_m": 0.02 * s}
    lines = {f"line{i}_pa": 2e5 + 1e4 * s + rng.normal(0, 50, n) for i in (1, 2, 3)}
    topics = {"/slave/actuators": TopicFrame(t, act), "/master/human/actuators": TopicFrame(t.copy(), dict(act)),
              "/master/motor/actuators": TopicFrame(tb, dict(act)), "/lines/pressure": TopicFrame(t.copy(), lines)}
    return RunSignals(topics=topics, t0_ns=T0, metadata={"kind": "free"})


def _verdicts(run: RunSignals) -> list:
    return [repr(sorted(v.__dict__.items())) for v in validate_run(run, SPEC).verdicts]


@pytest.mark.parametrize("jitter_b", [False, True])
def test_shared_clocks_give_the_verdicts_of_measuring_each(monkeypatch, jitter_b):
    run = _run(jitter_b)
    calls: list[str] = []
    real = integrity.TopicSummary.clock

    def counted(self, gap_factor, intervals=None):
        calls.append(self.start_s)
        return real(self, gap_factor, intervals)

    monkeypatch.setattr(integrity.TopicSummary, "clock", counted)
    shared = _verdicts(run)
    # topics in name order: the jittered motor clock sits between two of the shared one,
    # which is measured again after it (only the previous clock is kept)
    assert len(calls) == (3 if jitter_b else 1)
    monkeypatch.setattr(integrity, "_clock", lambda ts, gap_factor, last: real(ts, gap_factor))
    assert _verdicts(run) == shared
