"""Time-domain FOPDT fit and input excitation on signals of known dynamics (generated here
with scipy's continuous-time simulation, not with the fit's own discretisation)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal as sps

from mrlab.validate.analysis.excitation import active_span, excitation, noise_sigma
from mrlab.validate.analysis.fopdt import delayed, fit_fopdt_time


def _through(t, x, pole, delay, gain=1.0):
    """x(t) through gain e^{-s delay} / (1 + s / (2 pi pole)): delay by interpolation on a
    10x finer grid, the lag by scipy's lsim."""
    tf = np.linspace(t[0], t[-1], (t.size - 1) * 10 + 1)
    xf = np.interp(tf - delay, t, x, left=x[0])
    w = 2 * np.pi * pole
    _, y, _ = sps.lsim(([gain * w], [1.0, w]), xf, tf, X0=[x[0] * gain])
    return y[::10]


@pytest.mark.parametrize("pole,delay,f1,fs", [(1.0, 0.1, 1.0, 200.0), (0.4, 0.25, 1.5, 100.0), (2.5, 0.0, 3.0, 500.0)])
def test_fit_recovers_pole_delay_gain_on_a_single_sweep(pole, delay, f1, fs):
    t = np.arange(0, 50, 1 / fs)
    x = 0.01 * sps.chirp(t, 0.1, t[-1], f1)
    y = _through(t, x, pole, delay, gain=0.9) + np.random.default_rng(1).normal(0, 2e-5, t.size)
    e = excitation(x, fs)
    f = fit_fopdt_time(x, y, fs, f_lo_hz=e.f_lo_hz, f_hi_hz=e.f_hi_hz)
    assert f.pole_hz == pytest.approx(pole, rel=0.02)
    assert f.delay_s == pytest.approx(delay, abs=0.003)
    assert f.gain == pytest.approx(0.9, rel=0.01)
    assert f.vaf > 0.999 and not f.at_bound and f.pole_rel_se < 0.01


def test_fit_on_band_limited_noise_and_its_uncertainty_grows_with_noise():
    fs = 250.0
    t = np.arange(0, 60, 1 / fs)
    b, a = sps.butter(2, 6.0, fs=fs)
    x = 2e-3 * sps.lfilter(b, a, np.random.default_rng(2).normal(size=t.size))
    clean = _through(t, x, 2.25, 0.03)
    ses = []
    for noise in (1e-5, 2e-4):
        y = clean + np.random.default_rng(3).normal(0, noise, t.size)
        f = fit_fopdt_time(x, y, fs, f_lo_hz=0.1, f_hi_hz=6.0)
        assert f.pole_hz == pytest.approx(2.25, rel=0.05) and f.delay_s == pytest.approx(0.03, abs=0.005)
        ses.append(f.pole_rel_se)
    assert ses[1] > 3 * ses[0]


def test_fit_of_unrelated_output_explains_nothing():
    fs = 100.0
    t = np.arange(0, 60, 1 / fs)
    x = 0.01 * sps.chirp(t, 0.1, t[-1], 1.0)
    y = np.random.default_rng(4).normal(0, 1e-3, t.size)
    f = fit_fopdt_time(x, y, fs, f_lo_hz=0.1, f_hi_hz=1.0)
    assert f.vaf < 0.1


def test_fit_refuses_bad_arguments():
    with pytest.raises(ValueError, match="f_lo_hz"):
        fit_fopdt_time(np.zeros(500), np.zeros(500), 100.0, f_lo_hz=1.0, f_hi_hz=0.5)
    with pytest.raises(ValueError, match="at least 50 samples"):
        fit_fopdt_time(np.arange(40.0), np.arange(40.0), 100.0, f_lo_hz=0.1, f_hi_hz=1.0)
    with pytest.raises(ValueError, match="differ in length"):
        fit_fopdt_time(np.zeros(500), np.zeros(400), 100.0, f_lo_hz=0.1, f_hi_hz=1.0)


def test_fractional_delay_is_exact_on_a_cubic_and_holds_the_ends():
    v = (np.arange(30.0) - 10) ** 3 / 1000
    d = delayed(v, 2.3)
    n = np.arange(30.0)
    assert np.allclose(d[6:], (n[6:] - 2.3 - 10) ** 3 / 1000)
    assert d[0] == v[0]


def test_excitation_band_holds_and_noise_of_known_inputs():
    fs = 100.0
    t = np.arange(0, 60, 1 / fs)
    sweep = excitation(np.sin(2 * np.pi * (0.2 * t + (2.0 - 0.2) * t**2 / 120)), fs)
    assert 0.2 <= sweep.f_lo_hz < 0.3 and 1.8 < sweep.f_hi_hz <= 2.1 and sweep.still_fraction < 0.1
    stairs = excitation(np.floor(t / 1.5) * 1e-3, fs)
    assert stairs.still_fraction > 0.9
    tone = excitation(np.sin(2 * np.pi * 0.5 * t), fs)
    assert tone.octaves < 0.2
    rng = np.random.default_rng(0)
    assert noise_sigma(np.sin(t) + rng.normal(0, 0.01, t.size)) == pytest.approx(0.01, rel=0.1)
    x = np.r_[np.zeros(1000), np.sin(np.arange(2000) / 50), np.zeros(3000)]
    i0, i1 = active_span(x, fs)
    assert 840 <= i0 <= 1000 and 3000 <= i1 <= 3400  # 1 s before, 3 s after, half a 1 s window
