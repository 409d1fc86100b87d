"""C2 crossing behind a causal detector, on generated ramps with known truth over a grid
of slope, curvature, noise and sample rate (crossing_grid.py): the estimated latency is
never negative, lands within its own se of the truth, is exact on noise-free ramps of
any curvature, and the estimator refuses inputs that give no crossing to time."""

import math

import numpy as np
import pytest
from crossing_grid import SIGMA_PA, grid, ramp_pa, run_case

from mrlab.units import PSI_PA
from mrlab.validate.analysis.crossing import first_crossing


def _judge(outs):
    conclusive = [o for o in outs if math.isfinite(o.latency_s)]
    assert len(conclusive) >= 0.6 * len(outs)
    for o in conclusive:
        assert o.latency_s >= 0.0, o  # a causal detector: never before the crossing
        if o.noise_psi == 0.0:
            assert o.latency_s == pytest.approx(o.true_latency_s, abs=1e-5), o
        elif o.true_latency_s >= 0.0:
            assert abs(o.latency_s - o.true_latency_s) <= 4.0 * o.se_s + 1e-6, o
        else:  # the filtered detector fired on noise before the smooth crossing: reported as 0, not below
            assert o.latency_s <= 4.0 * o.se_s, o
    # the regime the simulator's 45 ft push is in (10 psi/s, curving) is timed to 1 ms
    fast = [o for o in conclusive if o.slope_psi_s >= 10 and o.true_latency_s >= 0]
    err = np.array([o.latency_s - o.true_latency_s for o in fast])
    assert fast and np.sqrt(np.mean(err**2)) < 1e-3


def test_grid_one_seed():
    _judge(grid(seeds=1))


@pytest.mark.slow
def test_grid_five_seeds():
    _judge(grid(seeds=5))


def test_curving_ramp_no_longer_lands_after_the_detector():
    """The simulator's case: 10 psi/s accelerating by 2/s at 1 kHz, 0.022 psi noise; a line
    through 0.1 s of it put the crossing after the fault (latency -5 ms)."""
    for seed in range(6):
        o = run_case(10.0, 2.0, 0.022, 1000.0, seed)
        assert 0.0 <= o.latency_s and abs(o.latency_s - o.true_latency_s) < 1.5e-3, o


@pytest.mark.parametrize("case", ["never_reaches", "above_from_start", "falling", "fault_far_below_sigma", "flat"])
def test_refuses_inputs_without_a_crossing(case):
    t = np.arange(0.0, 5.0, 1e-3)
    rng = np.random.default_rng(7)
    noise = rng.normal(0.0, 0.01 * PSI_PA, t.size)
    end = math.inf
    if case == "never_reaches":
        x = 0.8 * SIGMA_PA * t / t[-1]
    elif case == "above_from_start":
        x = 1.5 * SIGMA_PA + 0.1 * SIGMA_PA * t
    elif case == "falling":
        x = SIGMA_PA * (2.0 - t / 2.5)
    elif case == "fault_far_below_sigma":  # the rig faulted at half of sigma: no crossing to time it from
        x = ramp_pa(t, 2.0, 0.0)  # sigma at 4 s
        end = float(t[np.argmax(x > 0.5 * SIGMA_PA)])
    else:
        x = np.full(t.size, 0.5 * SIGMA_PA)
    assert first_crossing(t, np.abs(x + noise), SIGMA_PA, end_s=end) is None


def test_refuses_a_crossing_too_noisy_to_time():
    """0.4 psi/s under 0.1 psi of noise at 250 Hz: the crossing's se exceeds the spec's 2.5 ms
    gate, so the check says inconclusive instead of a number."""
    o = run_case(0.4, 0.0, 0.1, 250.0, 0)
    assert o.se_s > 0.0025 and math.isnan(o.latency_s)
