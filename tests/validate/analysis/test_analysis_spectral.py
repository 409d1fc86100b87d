"""Welch transfer function, FOPDT fit and bandwidth on signals with known dynamics."""

import numpy as np
import pytest
import vsynth as synth
from hypothesis import given, settings
from hypothesis import strategies as st

from mrlab.validate.analysis import bandwidth_3db, fit_fopdt, fopdt_response, transfer_function

FS = 200.0


def _chirp_run(pole_hz, delay_s, noise=0.0, seed=0, dur=120.0):
    t = np.arange(0, dur, 1 / FS)
    x = synth.chirp(t, 0.05, 2.0, 0.01)
    y = synth.first_order_delay(x, FS, pole_hz, delay_s)
    y = y + np.random.default_rng(seed).normal(0, noise, t.size)
    return x, y


def test_fopdt_recovers_pole_and_delay():
    x, y = _chirp_run(1.0, 0.1, noise=1e-4)
    te = transfer_function(x, y, FS, segment_s=20.0)
    band = te.band(0.1, 1.5)
    fit = fit_fopdt(te.freq_hz[band], te.h[band], weights=te.coherence[band])
    # spec tolerances from the issue: bandwidth within 10 %, delay within 10 ms
    assert fit.pole_hz == pytest.approx(1.0, rel=0.10)
    assert fit.delay_s == pytest.approx(0.1, abs=0.010)
    assert fit.gain == pytest.approx(1.0, rel=0.05)
    assert np.median(te.coherence[band]) > 0.95


def test_fopdt_distinguishes_a_slower_system():
    x, y = _chirp_run(0.5, 0.2, noise=1e-4)
    te = transfer_function(x, y, FS, segment_s=20.0)
    band = te.band(0.1, 1.5)
    fit = fit_fopdt(te.freq_hz[band], te.h[band], weights=te.coherence[band])
    assert fit.pole_hz == pytest.approx(0.5, rel=0.10)
    assert fit.delay_s == pytest.approx(0.2, abs=0.010)
    assert not fit.pole_hz == pytest.approx(1.0, rel=0.10)


def test_coherence_low_when_output_is_noise():
    x, _ = _chirp_run(1.0, 0.1)
    y = np.random.default_rng(1).normal(0, 0.01, x.size)
    te = transfer_function(x, y, FS, segment_s=20.0)
    assert np.mean(te.coherence[te.band(0.1, 1.0)]) < 0.3


@settings(max_examples=25, deadline=None)
@given(pole=st.floats(0.2, 5.0), delay=st.floats(0.0, 0.3), gain=st.floats(0.3, 3.0))
def test_fopdt_fit_exact_model_round_trip(pole, delay, gain):
    f = np.linspace(0.05, 2.0, 60)
    fit = fit_fopdt(f, fopdt_response(f, gain, pole, delay))
    assert fit.pole_hz == pytest.approx(pole, rel=1e-3)
    assert fit.delay_s == pytest.approx(delay, abs=1e-4)
    assert fit.gain == pytest.approx(gain, rel=1e-3)


def test_bandwidth_3db_of_known_pole_and_nan_when_never_reached():
    f = np.geomspace(0.01, 10, 400)
    assert bandwidth_3db(f, np.abs(fopdt_response(f, 2.0, 1.5, 0.1))) == pytest.approx(1.5, rel=0.01)
    assert np.isnan(bandwidth_3db(f[:50], np.abs(fopdt_response(f[:50], 1.0, 5.0, 0.0))))


def test_bad_inputs_name_the_parameter():
    with pytest.raises(ValueError, match="segment_s"):
        transfer_function(np.zeros(100), np.zeros(100), 100.0, segment_s=10.0)
    with pytest.raises(ValueError, match="rate_hz"):
        transfer_function(np.zeros(100), np.zeros(100), 0.0, segment_s=0.5)
    with pytest.raises(ValueError, match="freq_hz and h"):
        fit_fopdt(np.ones(5), np.ones(4))


def test_welch_estimates_match_scipy():
    """One FFT per segment for the three spectra: same numbers as scipy.signal.csd/welch."""
    from scipy import signal as sps

    rng = np.random.default_rng(5)
    x = np.cumsum(rng.normal(size=5000))
    y = np.convolve(x, [0.2, 0.5, 0.3], mode="same") + rng.normal(size=5000)
    te = transfer_function(x, y, 100.0, segment_s=5.0, overlap=0.5)
    kw = dict(fs=100.0, window="hann", nperseg=500, noverlap=250, detrend="linear")
    f, pxy = sps.csd(x, y, **kw)
    _, pxx = sps.welch(x, **kw)
    _, coh = sps.coherence(x, y, **kw)
    np.testing.assert_allclose(te.freq_hz, f)
    np.testing.assert_allclose(te.pxx, pxx, rtol=1e-9)
    np.testing.assert_allclose(te.h, pxy / pxx, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(te.coherence, coh, rtol=1e-8, atol=1e-12)
