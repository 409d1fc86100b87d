"""Pure series helpers of the exporter: known answers and inputs that must be refused."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrlab.replay.series import change_index, decimate_index, line_fit, nice_ticks, resample, spread_index


def test_decimate_1khz_to_50hz_keeps_first_sample_of_each_20ms_bin():
    t = np.arange(10_000) / 1000.0  # 10 s at 1 kHz
    idx = decimate_index(t, 50.0)
    assert idx.size == 500  # exactly 50 per second: bins are 20 samples wide
    np.testing.assert_array_equal(idx[:3], [0, 20, 40])


def test_decimate_slower_input_keeps_every_sample():
    t = np.arange(100) / 10.0
    np.testing.assert_array_equal(decimate_index(t, 50.0), np.arange(100))


@pytest.mark.parametrize("rate", [0.0, -1.0, np.nan, np.inf])
def test_decimate_refuses_bad_rate(rate):
    with pytest.raises(ValueError, match="rate_hz"):
        decimate_index(np.arange(3.0), rate)


def test_decimate_refuses_unsorted_time():
    with pytest.raises(ValueError, match="sorted"):
        decimate_index(np.array([0.0, 2.0, 1.0]), 10.0)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0, 100, allow_nan=False), min_size=1, max_size=300), st.floats(0.5, 200))
def test_decimate_property_one_index_per_occupied_bin(times, rate):
    t = np.sort(np.asarray(times))
    idx = decimate_index(t, rate)
    bins = np.floor((t - t[0]) * rate)
    assert idx[0] == 0
    assert np.all(np.diff(idx) > 0)
    assert len(idx) == len(np.unique(bins))  # one row per occupied bin, no more, no less


def test_spread_index_bounds():
    idx = spread_index(1_000_000, 5000)
    assert idx.size <= 5000 and idx[0] == 0 and idx[-1] == 999_999
    np.testing.assert_array_equal(spread_index(10, 5000), np.arange(10))
    with pytest.raises(ValueError, match="max_points"):
        spread_index(10, 1)


def test_resample_interpolates_and_refuses_to_extrapolate():
    t = np.array([0.0, 1.0, 2.0])
    v = np.array([0.0, 10.0, 20.0])
    out = resample(t, v, np.array([-0.5, 0.5, 1.5, 2.5]))
    assert np.isnan(out[0]) and np.isnan(out[3])  # outside the span: NaN, not a guess
    np.testing.assert_allclose(out[1:3], [5.0, 15.0], rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="t_from and values"):
        resample(t, v[:2], t)


def test_line_fit_recovers_known_line():
    x = np.linspace(-20, 20, 401)
    fit = line_fit(x, 0.945 * x + 0.3)
    assert fit is not None
    # exact data: slope and intercept to float rounding (1e-12)
    assert fit.slope == pytest.approx(0.945, abs=1e-12)
    assert fit.intercept == pytest.approx(0.3, abs=1e-12)
    assert fit.r2 == pytest.approx(1.0, abs=1e-12)
    assert "0.945" in fit.label("mm")


def test_line_fit_noise_gives_r2_below_one_and_skips_nan():
    rng = np.random.default_rng(1)
    x = np.linspace(0, 1, 1000)
    y = 2 * x + rng.normal(0, 0.1, x.size)
    y[::10] = np.nan
    fit = line_fit(x, y)
    assert fit.n == 900
    assert 0.9 < fit.r2 < 1.0  # noise sd 0.1 against a 2-unit span: r2 ~ 0.97
    assert fit.slope == pytest.approx(2.0, abs=0.05)  # 4 sigma of the slope estimate


def test_line_fit_undetermined_is_none_not_zero():
    assert line_fit(np.ones(10), np.arange(10.0)) is None  # x does not vary
    assert line_fit(np.array([1.0]), np.array([2.0])) is None
    with pytest.raises(ValueError, match="one shape"):
        line_fit(np.ones(3), np.ones(4))


def test_change_index():
    np.testing.assert_array_equal(change_index(np.array([0, 0, 1, 1, 1, 0, 3])), [0, 2, 5, 6])
    assert change_index(np.array([])).size == 0
    with pytest.raises(ValueError, match="1-D"):
        change_index(np.zeros((2, 2)))


def test_nice_ticks():
    np.testing.assert_allclose(nice_ticks(-21.0, 21.0, target=5), [-20, -10, 0, 10, 20])
    ticks = nice_ticks(0.0, 1.0, target=5)
    assert np.all(np.isin(np.round(ticks, 9), np.round(np.arange(0, 1.01, 0.2), 9)))
    assert nice_ticks(5.0, 5.0).size >= 1  # a flat range still gets a tick
    with pytest.raises(ValueError, match="finite"):
        nice_ticks(0.0, np.inf)
