"""The bottom extreme read without negating the block (`_Extreme.feed(v, -1)`) keeps the
figures of feeding -v, block by block, on plateaus, ties, short and long blocks; and a
column's digest is the same with and without non-finite samples' fast path."""

from __future__ import annotations

import numpy as np
import pytest

from mrlab.validate.stream import _PART, ColumnDigest, _Extreme


def _blocks(rng, kind: str, n: int) -> np.ndarray:
    if kind == "noise":
        return np.round(rng.normal(0, 1, n), 2)
    if kind == "clipped":
        return np.clip(np.round(rng.normal(0, 1, n), 3), -0.8, 0.9)
    if kind == "few":
        return rng.integers(-3, 4, n).astype(np.float64)
    return np.full(n, -2.5)  # one value


@pytest.mark.parametrize("kind", ["noise", "clipped", "few", "flat"])
@pytest.mark.parametrize("n", [1, 5, 4 * _PART, 4 * _PART + 1, 5000])
def test_bottom_without_negation_equals_feeding_the_negation(kind, n):
    rng = np.random.default_rng(n)
    a, b = _Extreme(), _Extreme()
    for _ in range(4):
        v = _blocks(rng, kind, n)
        a.feed(v, -1.0)
        b.feed(-v)
        assert a.vals.tolist() == b.vals.tolist()
        assert a.counts.tolist() == b.counts.tolist()
        assert (a.longest, a.open_run) == (b.longest, b.open_run)


def test_column_digest_with_and_without_non_finite_samples():
    rng = np.random.default_rng(3)
    v = np.round(rng.normal(0, 1, 3000), 2)
    t = np.arange(v.size) / 1000.0
    w = v.copy()
    w[[5, 700]] = np.nan
    w[900] = np.inf
    d_clean, d_holes = ColumnDigest(), ColumnDigest()
    d_clean.feed(v, t)
    d_holes.feed(w, t)
    i = int(np.argmax(np.abs(v)))
    assert (d_clean.absmax, d_clean.absmax_t_s) == (abs(v[i]), t[i])
    assert (d_holes.absmax, d_holes.n_nonfinite, d_holes.n_finite) == (np.inf, 3, 2997)
    empty = ColumnDigest()
    empty.feed(np.empty(0), np.empty(0))
    assert empty.n == 0 and np.isnan(empty.absmax)
