"""The IMU offsets (`twin.imu`): their 95 % intervals cover simulator runs with known
mounting offset and per-run bias at the nominal rate, and a run whose needle orientation
barely varies is refused with a reason (mount and bias cannot be told apart there)."""

from __future__ import annotations

import pytest
from scipy.stats import binom, chi2

from mrlab.twin.coverage import IMU_NAMES, imu_calibration


def _assert_calibrated(sc, p_tail: float = 1e-3) -> None:
    """Coverage inside the binomial band of a 95 % interval and the mean squared
    standardised error inside the chi-square band (both at tail probability `p_tail`)."""
    m = sc.n - sc.refused
    assert sc.refused == 0 and m == sc.n
    lo_c, hi_c = binom.ppf(p_tail, m, 0.95), binom.isf(p_tail, m, 0.95)
    lo_z, hi_z = chi2.ppf(p_tail, m), chi2.isf(p_tail, m)
    for name in IMU_NAMES:
        assert lo_c <= sc.covered[name] <= hi_c, (name, sc.covered[name], m)
        assert lo_z <= sc.z2[name] <= hi_z, (name, sc.z2[name] / m)


def test_imu_intervals_cover_known_offsets_bounded_grid():
    # both protocols that move the angulation, the shortest and longest line, 3 seeds:
    # 12 runs, about 2 s (the full grid is the slow test below)
    sc = imu_calibration(lengths_ft=(15.0, 45.0), truths=("high_friction_less_air",), seeds=3)
    assert sc.n == 12
    _assert_calibrated(sc)


@pytest.mark.slow
def test_imu_intervals_cover_known_offsets_full_grid():
    # staircase and chirp x 15/30/45 ft x the four truths x 8 seeds: 192 runs, about 40 s on a loaded machine
    sc = imu_calibration()
    assert sc.n == 192
    _assert_calibrated(sc)


def test_imu_offsets_refused_when_the_orientation_barely_varies():
    from mrlab.protocols import get_protocol
    from mrlab.sim import simulate
    from mrlab.twin.imu import fit_imu

    # insertion steps move the needle along its axis: the orientation stays put, so the
    # mounting rotation and the angle bias shift the readings alike
    est = fit_imu(simulate(get_protocol("insertion_steps").with_params(chirp_s=20.0), seed=1))
    assert [e["name"] for e in est] == list(IMU_NAMES)
    for e in est:
        assert not e["identifiable"] and e["value"] is None and e["lo"] is None and e["se"] is None
        assert "not identifiable" in e["reason"] and "varies too little to tell mount from bias" in e["reason"]


def test_imu_fit_needs_the_imu_and_the_slave_positions():
    import dataclasses

    from mrlab.schemas import registry
    from mrlab.sim import simulate
    from mrlab.twin.imu import fit_imu

    run = simulate("trapezoid", seed=1)
    assert len(fit_imu(run)) == 4  # the simulated run has both
    topic = registry().signals["imu_theta"][0].topic
    cut = dataclasses.replace(run, topics={k: v for k, v in run.topics.items() if k != topic})
    assert not cut.has("imu_theta") and fit_imu(cut) == []
