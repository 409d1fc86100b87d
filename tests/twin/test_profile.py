"""The profile scan (`twin.profile`) on problems with known truth: a smooth one, where its
likelihood-ratio interval must cover about 95 % of the time (and widen for correlated
noise), a breakaway-like one (events whose times move with the threshold, a cliff above
the truth), and refusals: a parameter the data do not bound reaches the scan's end."""

from __future__ import annotations

import numpy as np
import pytest

from mrlab.twin.profile import profile_scan

T = np.linspace(0.0, 20.0, 2000)


def _ar1(rng, n, rho, sd):
    w = rng.standard_normal(n) * sd
    e = np.empty(n)
    e[0] = w[0]
    for i in range(1, n):
        e[i] = rho * e[i - 1] + w[i]
    return e * np.sqrt(1 - rho ** 2)


def _linear_case(rng, rho):
    """y = v g(t) + noise (sd 1 after whitening); truth v = 0.3."""
    g = 0.8 * np.sin(0.7 * T) + 0.4
    y = 0.3 * g + _ar1(rng, T.size, rho, 1.0)
    return lambda values: [v * g - y for v in values]


@pytest.mark.parametrize("rho,block", [(0.0, 50), (0.5, 100)])
def test_smooth_problem_intervals_cover(rho, block):
    rng = np.random.default_rng(3)
    hits, half = 0, []
    n = 60
    for _ in range(n):
        res = profile_scan(_linear_case(rng, rho), 0.02, 5.0, block)
        hits += res.lo <= 0.3 <= res.hi
        half.append(0.5 * (res.hi - res.lo))
        assert not res.lo_at_bound and not res.hi_at_bound
    assert hits / n >= 0.85, hits
    g = 0.8 * np.sin(0.7 * T) + 0.4
    exact = 1.96 / np.linalg.norm(g)  # white noise: the analytic 95 % half-width
    # AR(1) noise with rho 0.5: the variance of the mean grows (1 + rho) / (1 - rho) = 3x;
    # the blocked dispersion must widen the interval by about sqrt(3)
    want = exact * (1.0 if rho == 0.0 else np.sqrt(3.0))
    assert np.median(half) == pytest.approx(want, rel=0.25)


def _breakaway_case(rng, threshold):
    """Slips at instants the threshold decides: drive ramps at a rate per event; the signal
    steps by 1 (smoothed over 20 samples) when the drive reaches the threshold; an event
    whose drive peaks below it never happens (the cliff above the truth)."""
    starts = np.arange(1.0, 19.0, 1.5)
    rates = rng.uniform(0.5, 2.0, starts.size)
    peaks = threshold * rng.uniform(1.02, 1.4, starts.size)  # the drive stops once it has slipped

    def model(v):
        out = np.zeros(T.size)
        for s, rate, peak in zip(starts, rates, peaks):
            if v <= peak:
                t_slip = s + v / rate
                out += 0.5 * (1.0 + np.tanh((T - t_slip) / 0.04))
        return out

    y = model(threshold) + rng.standard_normal(T.size) * 0.2
    return lambda values: [(model(v) - y) / 0.2 for v in values]


def test_breakaway_problem_recovered_within_its_interval():
    rng = np.random.default_rng(7)
    hits = 0
    for _ in range(20):
        res = profile_scan(_breakaway_case(rng, 0.07), 0.01, 1.4, 40)
        hits += res.lo <= 0.07 <= res.hi
        assert abs(res.value / 0.07 - 1) < 0.05 and res.hi / res.lo < 1.5
        assert res.costs[min(res.costs, key=lambda v: abs(v - 0.07 * 1.5))] > res.cost + 100  # the cliff above
    assert hits >= 17


def test_unbounded_parameter_reaches_the_scan_end():
    # data that do not depend on v at all; then data that do not depend on it above 0.5
    rng = np.random.default_rng(1)
    y = rng.standard_normal(T.size)
    res = profile_scan(lambda values: [y for _ in values], 0.05, 2.0, 50)
    assert res.hi_at_bound and res.lo_at_bound  # flat: every value is compatible
    res = profile_scan(lambda values: [y + 10 * np.clip(0.5 - v, 0, None) for v in values], 0.05, 2.0, 50)
    assert res.hi_at_bound and not res.lo_at_bound


def test_bad_range_is_refused():
    with pytest.raises(ValueError, match="lower < upper"):
        profile_scan(lambda values: [np.zeros(3) for _ in values], 1.0, 0.5, 1)
