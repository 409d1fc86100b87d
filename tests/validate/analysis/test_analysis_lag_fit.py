"""Cross-correlation lag, line fits and error statistics against known answers."""

import numpy as np
import pytest
import vsynth as synth
from hypothesis import given, settings
from hypothesis import strategies as st

from mrlab.validate.analysis import align, clock_stats, error_stats, line_fit, xcorr_lag

FS = 1000.0


def _band_noise(seed, n=6000):
    """White noise low-passed at 20 Hz: broadband enough for one sharp correlation peak."""
    from scipy import signal as sps

    b, a = sps.butter(2, 20.0, fs=FS)
    return sps.lfilter(b, a, np.random.default_rng(seed).normal(size=n))


@settings(max_examples=20, deadline=None)
@given(delay_ms=st.integers(0, 300))
def test_xcorr_lag_recovers_integer_delays(delay_ms):
    x = _band_noise(delay_ms)
    d = delay_ms
    y = np.r_[np.full(d, x[0]), x[: x.size - d]]
    lag = xcorr_lag(x, y, FS, max_lag_s=0.5)
    assert lag.lag_s == pytest.approx(d / FS, abs=1.5e-3)  # within ~one sample


def test_xcorr_lag_of_trapezoid_through_fopdt():
    t = np.arange(0, 30, 1 / FS)
    x = synth.trapezoid(t, pk_pk=0.03, period_s=5.0)
    y = synth.first_order_delay(x, FS, 20.0, 0.1)  # fast pole: lag ~ delay + 1/(2 pi 20)
    lag = xcorr_lag(x, y, FS, max_lag_s=1.0)
    assert lag.lag_s == pytest.approx(0.1 + 1 / (2 * np.pi * 20), abs=0.01)
    assert lag.peak_corr > 0.99


def test_xcorr_negative_lag_when_y_leads():
    x = _band_noise(3)
    y = np.r_[x[50:], np.full(50, x[-1])]
    assert xcorr_lag(x, y, FS, max_lag_s=0.2).lag_s == pytest.approx(-0.05, abs=1.5e-3)


def test_line_fit_known_line_and_identity_deviation():
    x = np.linspace(0, 0.04, 41)
    f = line_fit(x, 0.95 * x + 0.001)
    assert f.slope == pytest.approx(0.95, abs=1e-12)
    assert f.intercept == pytest.approx(0.001, abs=1e-12)
    assert f.r == pytest.approx(1.0, abs=1e-12)
    assert f.rms_from_identity > 0
    with pytest.raises(ValueError, match="constant"):
        line_fit(np.ones(5), np.arange(5.0))


def test_error_stats_known_values():
    e = np.array([1.0, -1.0, 1.0, -1.0, 2.0])
    s = error_stats(e)
    assert s.rms == pytest.approx(np.sqrt(8 / 5))
    assert s.max_abs == 2.0 and s.mean == pytest.approx(0.4)


def test_clock_stats_and_gaps():
    t = np.arange(1000) / 100.0
    t = np.delete(t, np.arange(500, 520))  # 0.21 s gap
    c = clock_stats(t)
    assert c.rate_hz == pytest.approx(100.0)
    assert c.n_gaps == 1 and c.max_gap_s == pytest.approx(0.21)
    t2 = t.copy()
    t2[10] = t2[9]
    assert clock_stats(t2).n_nonmonotonic == 1


def test_align_different_clocks():
    ta = np.arange(0, 10, 0.001)
    tb = np.arange(0.0005, 10, 0.01)
    t, a, b = align(ta, np.sin(ta), tb, np.sin(tb))
    assert t[0] >= 0.0005 and t[-1] <= 9.9905
    np.testing.assert_allclose(a, b, atol=1e-4)  # linear interpolation error at 100 Hz
    with pytest.raises(ValueError, match="overlap"):
        align(ta, ta, tb + 100, tb)


def test_xcorr_lag_unbiased_on_slow_signals():
    """Few slow periods: a plain correlation sum drifts to 0 lag; the per-overlap Pearson
    score does not."""
    t = np.arange(0, 30, 0.01)
    x = np.sin(2 * np.pi * 0.13 * t) + 0.5 * np.sin(2 * np.pi * 0.2 * t + 1)
    y = np.sin(2 * np.pi * 0.13 * (t - 0.05)) + 0.5 * np.sin(2 * np.pi * 0.2 * (t - 0.05) + 1)
    assert xcorr_lag(x, y, 100.0, max_lag_s=0.5).lag_s == pytest.approx(0.05, abs=1e-3)
    assert xcorr_lag(x, x, 100.0, max_lag_s=0.5).lag_s == pytest.approx(0.0, abs=1e-9)


def test_doctests_of_the_analysis_modules():
    import doctest

    import mrlab.validate.analysis as pkg
    from mrlab.validate.analysis import fit, lag, quality, spectral, steps, timebase

    for mod in (fit, lag, quality, spectral, steps, timebase):
        res = doctest.testmod(mod)
        assert res.failed == 0, mod.__name__
    assert pkg.__all__


def test_non_finite_input_is_refused_by_name():
    x = np.sin(np.arange(100.0))
    y = x.copy()
    y[5] = np.nan
    with pytest.raises(ValueError, match="y has 1 non-finite"):
        xcorr_lag(x, y, 100.0, max_lag_s=0.1)
    from mrlab.validate.analysis import detect_plateaus, transfer_function

    with pytest.raises(ValueError, match="x has 1 non-finite"):
        transfer_function(y, x, 100.0, segment_s=0.2)
    with pytest.raises(ValueError, match="x has 1 non-finite"):
        detect_plateaus(np.arange(100.0), y, speed_tol=1.0, min_duration_s=1.0)
