"""Shared controllers: the C2 fault monitor and the C3 angle controller."""

from __future__ import annotations

import numpy as np
import pytest

from mrlab.sim import AngleCompensation, AngleController, PressureFaultMonitor
from mrlab.sim.fktable import fk_table


def test_fault_monitor_filters_then_latches():
    """The detector's first-order low-pass (50 Hz): a step to 1.5 sigma crosses sigma
    after ln(3) / (2 pi 50) = 3.5 ms; unwatched lines and NaN readings never fault."""
    sig = 20684.3
    m = PressureFaultMonitor(sig, lines=(0, 1))
    assert m.update([0.0, float("nan"), 1e6], 1e-4) == 0  # line3 not watched, NaN skipped
    k = 0
    while not m.faulted:
        k += 1
        m.update([0.0, -1.5 * sig, 0.0], 1e-4)
        assert k < 1000
    assert k * 1e-4 == pytest.approx(np.log(3) / (2 * np.pi * 50), abs=1.5e-4)
    assert m.fault_mask == 2
    assert m.update([0.0, 0.0, 0.0], 1e-4) == 2  # latched
    m.reset()
    assert m.fault_mask == 0 and m.filtered == [0.0, 0.0, 0.0]


def test_fault_monitor_ignores_spikes_and_bad_input():
    m = PressureFaultMonitor(20684.3)
    assert m.update([3 * 20684.3, 0.0, 0.0], 1e-3) == 0  # one sample at 3 sigma: filtered to 0.8 sigma
    with pytest.raises(ValueError, match="sigma_pa"):
        PressureFaultMonitor(0.0)
    with pytest.raises(ValueError, match="lines"):
        PressureFaultMonitor(1.0, lines=(3,))
    with pytest.raises(ValueError, match="filter_hz"):
        PressureFaultMonitor(1.0, filter_hz=0.0)
    with pytest.raises(ValueError, match="pressures_pa"):
        m.update([1.0, 2.0], 1e-3)
    with pytest.raises(ValueError, match="dt_s"):
        m.update([1.0, 2.0, 3.0], 0.0)


def test_angle_controller_pi_and_clamp():
    c = AngleController((0.5, 0.2), (2.0, 1.0), limit_rad=0.1)
    out = c.update(0.01, (0.02, 0.01), (0.0, 0.0))
    # kp e + ki e dt
    np.testing.assert_allclose(out, [0.5 * 0.02 + 2.0 * 0.02 * 0.01, 0.2 * 0.01 + 1.0 * 0.01 * 0.01])
    for _ in range(10000):
        out = c.update(0.01, (1.0, -1.0), (0.0, 0.0))
    np.testing.assert_allclose(out, [0.1, -0.1])  # clamped, integral bounded
    with pytest.raises(ValueError, match="dt"):
        c.update(0.0, (0, 0), (0, 0))
    with pytest.raises(ValueError, match="kp"):
        AngleController((-1.0, 0.0), (0.0, 0.0), 0.1)


def test_compensation_through_the_table_jacobian_corrects_an_angle_error():
    """T^-1 from the FK table: the correction for a small angle error, applied to the
    strokes, moves the needle by that error to first order (3 % for 0.01 rad); the
    transposed map does not."""
    tab = fk_table()
    q0 = (0.004, -0.006)
    (th0, ph0), jac = tab.angles_and_jacobian(*q0)
    d = np.array([0.01, -0.005])
    dq = np.linalg.solve(jac, d)
    th1, ph1 = tab.angles(q0[0] + dq[0], q0[1] + dq[1])
    np.testing.assert_allclose([th1 - th0, ph1 - ph0], d, rtol=0.03)
    bad = np.linalg.solve(jac.T, d)
    th2, ph2 = tab.angles(q0[0] + bad[0], q0[1] + bad[1])
    assert not np.allclose([th2 - th0, ph2 - ph0], d, rtol=0.03)
    # the law: a pure P controller (ki = 0) on that error returns kp J^-1 e
    comp = AngleCompensation(tab, kp=1.0, ki_hz=0.0, limit_rad=0.5)
    got = comp.update(0.01, q0, (th0 + d[0], ph0 + d[1]), th0, ph0)
    np.testing.assert_allclose(got, dq, rtol=1e-9)
