"""Protocols: data, reference inputs with known shapes, and bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrlab.kinds import KINDS
from mrlab.protocols import PROTOCOLS, get_protocol
from mrlab.protocols.waveforms import log_chirp, staircase, trapezoid


def test_every_protocol_builds_a_finite_reference_of_its_duration():
    assert len({p.name for p in PROTOCOLS}) == len(PROTOCOLS)
    for p in PROTOCOLS:
        assert p.kind in KINDS
        r = p.reference(100.0)
        assert r.t_s.shape[0] == round(p.duration_s * 100)
        assert np.all(np.isfinite(r.human))
        assert all(0 <= m.t_s <= p.duration_s for m in r.markers)


def test_staircase_protocol_is_40_steps_of_1_mm_each_way():
    r = get_protocol("staircase").reference(1000.0)
    x = r.human[:, 0]
    p = get_protocol("staircase").params
    k = np.round((p["lead_s"] + np.arange(81) * p["period_s"] - 0.05) * 1000).astype(int) - 1
    holds = x[k]  # the level at the end of every hold, from the lead-in on
    steps = np.round(np.diff(holds) * 1e3, 6)
    assert np.count_nonzero(steps == 1.0) == 40 and np.count_nonzero(steps == -1.0) == 40
    assert x.min() == pytest.approx(p["start_m"]) and x.max() == pytest.approx(p["start_m"] + 0.040)


def test_trapezoid_and_chirp_shapes():
    t = np.arange(0, 10, 1e-3)
    y = trapezoid(t, low_m=-0.015, high_m=0.015, period_s=5.0)
    assert np.ptp(y) == pytest.approx(0.030)
    assert np.mean(np.abs(y) == 0.015) == pytest.approx(0.5, abs=0.01)  # half the period in holds
    c = log_chirp(t, f0_hz=0.1, f1_hz=1.0, sweep_s=10.0, amplitude=0.008, taper_s=0.0)
    assert np.max(np.abs(c)) <= 0.008 + 1e-12
    zc = np.flatnonzero(np.diff(np.signbit(c[8000:])))  # last 2 s: near 1 Hz -> ~2 crossings/s
    assert 3 <= zc.size <= 5


def test_with_params_and_unknown_names():
    p = get_protocol("penetration").with_params(osc_hz=(0.0,))
    assert p.params["osc_hz"] == (0.0,)
    with pytest.raises(ValueError, match="unknown parameters"):
        get_protocol("chirp").with_params(nope=1)
    with pytest.raises(ValueError, match="unknown protocol"):
        get_protocol("nope")
    with pytest.raises(ValueError, match="rate_hz"):
        get_protocol("chirp").reference(1.0)


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 50), st.floats(1e-4, 5e-3), st.floats(0.5, 3.0))
def test_staircase_returns_to_start(n, step, period):
    t = np.arange(0, 2 * n * period + 1.0, 0.01)
    y = staircase(t, start_m=-0.01, step_m=step, n_steps=n, period_s=period, move_s=0.2 * period)
    assert y[-1] == pytest.approx(-0.01)
    assert y.max() == pytest.approx(-0.01 + n * step, rel=1e-9)


def test_protocols_carry_the_bench_line_of_their_figures():
    ft = 0.3048
    for p in PROTOCOLS:
        expect = 15 * ft if p.kind in ("insertion_steps", "insertion_force", "penetration") else 40 * ft
        assert p.line_length_m == pytest.approx(expect), p.name  # A6: 40 ft; N2: 15 ft


def test_with_params_recomputes_the_duration():
    p = get_protocol("penetration")
    four = p.with_params(osc_hz=(0.0, 5.0, 10.0, 20.0))  # C1's modes, one trial each
    assert four.duration_s == pytest.approx(1.0 + 4 * p.params["trial_s"])
    assert four.reference(100.0).t_s[-1] == pytest.approx(four.duration_s)
    assert len(four.reference(100.0).setup_changes) == 4
    assert p.with_params(osc_hz=(20.0, 20.0), duration_s=2.0).duration_s == 2.0  # an explicit one wins
    short = get_protocol("staircase").with_params(n_steps=10)
    assert short.duration_s < get_protocol("staircase").duration_s
    fixed = get_protocol("virtual_fixture").with_params(amplitude_m=0.004)  # a fixed-length protocol
    assert fixed.duration_s == get_protocol("virtual_fixture").duration_s


def test_c1_needle_starts_clear_of_the_phantom():
    """C1's input is a constant 45 mm/s: the needle meets the phantom after the insertion
    line has settled to it (>= 0.3 s of travel), not during the start-up transient."""
    for name in ("penetration", "penetration_baseline"):
        p = get_protocol(name).params
        assert p["skin_gap_m"] / p["speed_m_s"] >= 0.3
        assert p["skin_gap_m"] + 0.010 < p["travel_m"]  # room to tent and puncture
