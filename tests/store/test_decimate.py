"""Decimation: known answers, a reference LTTB, properties (first/last kept, never more
than max_points, min/max keeps the extremes) and bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mrlab.store.decimate import lttb, lttb_indices, minmax, minmax_indices


def _reference_lttb(x: list[float], y: list[float], threshold: int) -> list[int]:
    """Steinarsson's algorithm as published, one loop, plain Python."""
    n = len(x)
    every = (n - 2) / (threshold - 2)
    a, out = 0, [0]
    for i in range(threshold - 2):
        lo, hi = int(np.floor((i + 1) * every)) + 1, int(np.floor((i + 2) * every)) + 1
        hi = min(hi, n)
        ax_, ay_ = (sum(x[lo:hi]) / (hi - lo), sum(y[lo:hi]) / (hi - lo)) if lo < n - 1 else (x[-1], y[-1])
        s, e = int(np.floor(i * every)) + 1, int(np.floor((i + 1) * every)) + 1
        e = min(e, n - 1)
        best, pick = -1.0, s
        for j in range(s, e):
            area = abs((x[a] - ax_) * (y[j] - y[a]) - (x[a] - x[j]) * (ay_ - y[a]))
            if area > best:
                best, pick = area, j
        out.append(pick)
        a = pick
    out.append(n - 1)
    return out


def test_minmax_known_answer() -> None:
    y = np.array([0, 5, 1, 9, 2, -3, 4, 0], dtype=float)
    # interior [5, 1, 9 | 2, -3, 4]: bucket mins at 2, 5; maxes at 3, 6
    np.testing.assert_array_equal(minmax_indices(np.arange(8), y, 6), [0, 2, 3, 5, 6, 7])
    t, v = minmax(np.arange(8) * 10, y, 6)
    np.testing.assert_array_equal(t, [0, 20, 30, 50, 60, 70])
    np.testing.assert_array_equal(v, [0, 1, 9, -3, 4, 0])


def test_lttb_known_answer() -> None:
    # one bucket {1, 2, 3} between (0, 0) and (4, 0): the spike at 2 has the largest area
    np.testing.assert_array_equal(lttb_indices(np.arange(5), [0, 0, 10, 0, 0], 3), [0, 2, 4])
    # a straight line has zero area everywhere: the first sample of each bucket wins
    np.testing.assert_array_equal(lttb_indices(np.arange(10), np.arange(10.0), 4), [0, 1, 5, 9])


def test_lttb_matches_the_reference_on_noise() -> None:
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.integers(1, 5, 2000)) * 1_000_000  # ns, uneven steps
    y = rng.normal(size=2000).cumsum()
    got = lttb_indices(t, y, 137)
    x = (t - t[0]).astype(float).tolist()
    assert got.tolist() == _reference_lttb(x, y.tolist(), 137)


def test_short_signals_come_back_whole() -> None:
    t, y = np.arange(5), np.array([3.0, 1, 4, 1, 5])
    for f in (minmax, lttb):
        tt, yy = f(t, y, 10)
        np.testing.assert_array_equal(tt, t)
        np.testing.assert_array_equal(yy, y)


@pytest.mark.parametrize(
    "args, match",
    [
        ((np.arange(3), np.arange(4.0), 10), "same length|one length"),
        ((np.arange(3), np.arange(3.0), 1), "max_points"),
        ((np.arange(3), np.array([0, np.nan, 1]), 10), "NaN at index 1"),
        ((np.array([0, 2, 1]), np.arange(3.0), 10), "non-decreasing"),
        ((np.arange(3), np.arange(3.0), 2.5), "max_points"),
    ],
)
def test_bad_input_names_the_parameter(args, match) -> None:
    for f in (minmax, lttb):
        with pytest.raises(ValueError, match=match):
            f(*args)


def test_minmax_needs_room_for_one_bucket() -> None:
    with pytest.raises(ValueError, match="max_points must be an integer >= 4"):
        minmax(np.arange(10), np.arange(10.0), 3)


_signals = st.tuples(
    arrays(np.float64, st.integers(2, 3000), elements=st.floats(-1e6, 1e6, allow_nan=False)),
    st.integers(4, 400),
)


@settings(max_examples=100, deadline=None)
@given(_signals)
def test_properties(data) -> None:
    y, max_points = data
    t = np.arange(y.size) * 1_000_000
    for f, idx_f in ((minmax, minmax_indices), (lttb, lttb_indices)):
        idx = idx_f(t, y, max_points)
        assert len(idx) <= max_points
        assert idx[0] == 0 and idx[-1] == y.size - 1
        assert np.all(np.diff(idx) > 0)
        tt, yy = f(t, y, max_points)
        np.testing.assert_array_equal(yy, y[idx])
    _, yy = minmax(t, y, max_points)
    assert yy.max() == y.max() and yy.min() == y.min()
