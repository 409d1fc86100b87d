"""integrity.jitter measures the spread of ordinary intervals; gaps go to max_gap.
Known truth: timestamps = uniform clock + gaussian jitter of a known sigma."""

import numpy as np
import pytest
from vruns import verdicts_of

from mrlab.signals import RunSignals
from mrlab.validate import validate_run
from mrlab.validate.analysis import clock_stats


def _clock(n=20000, rate=1000.0, sigma_s=0.0, seed=0):
    rng = np.random.default_rng(seed)
    return np.arange(n) / rate + rng.normal(0, sigma_s, n)


def test_one_200ms_gap_on_a_perfect_clock_passes_jitter_fails_max_gap(spec):
    t = np.arange(10000) / 1000.0
    t = np.r_[t[:4000], t[4200:]]  # one 200 ms hole
    run = RunSignals.from_flat(t, {"slave_q1": 0.01 * np.sin(t), "line1": 1e3 * np.cos(t)}, metadata={"kind": "free"})
    g = verdicts_of(validate_run(run, spec), "integrity")
    j = g["jitter@/slave/actuators"]
    assert j.status == "pass" and j.value == pytest.approx(0.0, abs=1e-9)
    gap = g["max_gap@/slave/actuators"]
    assert gap.status == "fail" and gap.value == pytest.approx(0.201, abs=1e-9)
    assert j.details["n_gaps"] == 1


@pytest.mark.parametrize("sigma_frac", [0.0, 0.01, 0.03, 0.05])
@pytest.mark.parametrize("n_gaps", [0, 1, 20])
def test_jitter_tracks_the_true_interval_spread_whatever_the_gaps(sigma_frac, n_gaps):
    """Interval sd of iid timestamp noise sigma is sqrt(2) sigma: within 5 % of truth
    (+ 1e-9 floor) with and without gaps; measured: |error| < 2 % at n = 20000."""
    dt = 1e-3
    t = _clock(sigma_s=sigma_frac * dt / np.sqrt(2), seed=int(100 * sigma_frac) + n_gaps)
    t = np.sort(t)
    for k in range(n_gaps):  # holes of 50..250 ms
        i = 500 + 900 * k
        t[i:] += 0.05 + 0.01 * k
    cs = clock_stats(t, gap_factor=3.0)
    assert cs.n_gaps == n_gaps
    assert cs.jitter == pytest.approx(sigma_frac, rel=0.05, abs=1e-9)
    assert cs.jitter_mad == pytest.approx(sigma_frac, rel=0.05, abs=1e-9)


def test_a_really_jittery_clock_still_fails(spec):
    t = np.sort(_clock(n=5000, sigma_s=0.15e-3, seed=3))  # interval sd ~21 % of 1 ms
    run = RunSignals.from_flat(t, {"slave_q1": 0.01 * np.sin(t)}, metadata={"kind": "free"})
    j = verdicts_of(validate_run(run, spec), "integrity")["jitter@/slave/actuators"]
    assert j.status == "fail" and j.value == pytest.approx(0.21, abs=0.02)


def test_many_late_samples_are_jitter_not_gaps():
    """Late samples (1.8 x median) stay ordinary intervals: they are the clock's spread."""
    dt = np.full(9999, 1e-3)
    dt[::10] = 1.8e-3
    dt[1::10] = 0.2e-3
    t = np.r_[0, np.cumsum(dt)]
    cs = clock_stats(t, gap_factor=3.0)
    assert cs.n_gaps == 0
    assert cs.jitter == pytest.approx(np.std(dt) / 1e-3, rel=1e-9) and cs.jitter > 0.3


def test_too_few_intervals_is_inconclusive(spec):
    t = np.arange(8) * 1e-3
    run = RunSignals.from_flat(t, {"slave_q1": t}, metadata={"kind": "free"})
    j = verdicts_of(validate_run(run, spec), "integrity")["jitter@/slave/actuators"]
    assert j.status == "inconclusive" and "too few" in j.reason
