"""Plateau and staircase segmentation on synthetic staircases with known steps."""

import numpy as np
import pytest
import vsynth as synth
from hypothesis import given, settings
from hypothesis import strategies as st

from mrlab.validate.analysis import detect_plateaus, nonfinite_fraction, saturation, segment_staircase

FS = 1000.0


def test_staircase_segmentation_counts_steps_and_reversals():
    t, x = synth.staircase(FS, step_m=1e-3, n_steps=40, cycles=1)
    x = x + np.random.default_rng(0).normal(0, 2e-5, x.size)
    st_ = segment_staircase(t, x, min_step=0.5e-3, speed_tol=2e-3, min_hold_s=0.3)
    assert len(st_.plateaus) == 81
    assert len(st_.steps) == 80
    assert [r.direction for r in st_.runs] == [1, -1]
    assert st_.reversals == [40]
    np.testing.assert_allclose(np.diff(st_.levels)[:40], 1e-3, atol=2e-5)  # 5 x noise/sqrt(n)


@settings(max_examples=15, deadline=None)
@given(step_mm=st.sampled_from([0.2, 0.5, 1.0, 2.0]), n=st.integers(3, 12))
def test_plateau_levels_recovered(step_mm, n):
    t, x = synth.staircase(FS, step_m=step_mm * 1e-3, n_steps=n, hold_s=0.6, ramp_s=0.05)
    st_ = segment_staircase(t, x, min_step=step_mm * 0.5e-3, speed_tol=step_mm * 1e-3, min_hold_s=0.2)
    assert len(st_.plateaus) == 2 * n + 1
    assert len(st_.reversals) == 1


def test_no_plateaus_in_a_sine():
    t = np.arange(0, 10, 1 / FS)
    x = 0.01 * np.sin(2 * np.pi * 0.5 * t)
    assert detect_plateaus(t, x, speed_tol=1e-3, min_duration_s=0.5) == []


def test_saturation_flat_top_detected_only_on_noisy_signal():
    t = np.arange(0, 10, 1 / FS)
    rng = np.random.default_rng(0)
    x = np.sin(2 * np.pi * 0.2 * t) + rng.normal(0, 0.01, t.size)
    clipped = np.minimum(x, 0.8)
    s = saturation(clipped)
    assert s.saturated and s.level == pytest.approx(0.8)
    assert s.fraction == pytest.approx(np.mean(clipped == 0.8), rel=0.05)
    assert not saturation(x).saturated
    _, held = synth.staircase(FS, n_steps=5)  # noise-free simulated holds: not saturation
    assert not saturation(held).saturated
    trap = synth.trapezoid(t, pk_pk=0.03, period_s=5.0)  # noise-free flat tops: not saturation
    assert not saturation(trap).saturated
    assert saturation(trap + rng.normal(0, 1e-5, t.size)).fraction == 0.0  # noisy flats are not exact
    assert not saturation(np.full(100, 3.0)).saturated


def test_nonfinite_fraction():
    x = np.ones(100)
    x[:3] = np.nan
    x[3] = np.inf
    assert nonfinite_fraction(x) == pytest.approx(0.04)


def test_saturation_ignores_quantised_peaks_but_not_quantised_clipping():
    t = np.arange(0, 20, 1 / FS)
    rng = np.random.default_rng(4)
    x = np.sin(2 * np.pi * 0.2 * t) + rng.normal(0, 0.003, t.size)
    q = np.round(x / 0.002) * 0.002  # an ADC with 0.002 steps: peaks dwell on a few levels
    assert not saturation(q).saturated
    clipped = np.round(np.clip(x, -0.7, 0.7) / 0.002) * 0.002
    s = saturation(clipped)
    assert s.saturated and abs(s.level) == pytest.approx(0.7, abs=0.002)
    assert s.fraction == pytest.approx(np.mean(np.abs(clipped) >= 0.7 - 1e-12), rel=0.1)


def test_saturation_needs_samples_off_the_flat_to_call_it_noise():
    """A noise-free channel stuck at one value but for a few steps (the IMU quaternion of
    a slave held by friction) is not a clipped sensor: its few steps are no noise floor."""
    rng = np.random.default_rng(1)
    x = np.full(3000, 0.9655)
    x[1500:1510] = 0.9655 - np.sort(rng.uniform(0, 3e-4, 10))  # ten distinct steps, then back
    assert not saturation(x).saturated
    # a noisy ramp clipped for ~90 % of the run still has ~300 samples of noise: caught
    y = np.minimum(np.linspace(0.0, 2.0, 3000) + rng.normal(0, 0.01, 3000), 0.2)
    s = saturation(y)
    assert s.saturated and s.level == pytest.approx(0.2) and s.fraction > 0.85
