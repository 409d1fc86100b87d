"""Shared controllers: the C2 fault monitor and the C3 angle controller."""

from __future__ import annotations

import numpy as np
import pytest

from mrlab.kinematics import absolute_stroke, forward
from mrlab.sim import AngleController, PressureFaultMonitor, angle_jacobian, angle_to_actuator


def test_fault_monitor_latches_first_crossing():
    m = PressureFaultMonitor(20684.3, lines=(0, 1))
    p = np.zeros((10, 3))
    p[6, 1] = -21000.0
    p[3, 2] = 1e6  # line3 not watched
    assert m.first_crossing(p) == 6
    assert m.update([0.0, 0.0, 0.0]) == 0 and not m.faulted
    assert m.update([0.0, -21000.0, 0.0]) == 2
    assert m.update([0.0, 0.0, 0.0]) == 2  # latched
    m.reset()
    assert m.fault_mask == 0


def test_fault_monitor_quiet_below_sigma_and_bad_input():
    m = PressureFaultMonitor(20684.3)
    assert m.first_crossing(np.full((100, 3), 20684.0)) is None
    with pytest.raises(ValueError, match="sigma_pa"):
        PressureFaultMonitor(0.0)
    with pytest.raises(ValueError, match="lines"):
        PressureFaultMonitor(1.0, lines=(3,))
    with pytest.raises(ValueError, match="pressures_pa"):
        m.update([1.0, 2.0])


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


def test_inverse_jacobian_maps_angle_change_to_strokes():
    """T^-1: a small angle change through the inverse Jacobian, then FK, gives back the
    change to first order (3 % for a 0.01 rad change: theta is curved in q1 - q2)."""
    q0 = absolute_stroke(0.0)
    jac = angle_jacobian(q0, q0)
    d = np.array([0.01, -0.005])
    dq = angle_to_actuator(d, jac)
    fk0 = forward(q0, q0)
    fk1 = forward(q0 + dq[0], q0 + dq[1])
    got = np.array([fk1.theta_rad - fk0.theta_rad, fk1.phi_rad - fk0.phi_rad])
    np.testing.assert_allclose(got, d, rtol=0.03)
    # and a wrong map (the transpose) does not
    bad = angle_to_actuator(d, jac.T)
    fk2 = forward(q0 + bad[0], q0 + bad[1])
    assert not np.allclose([fk2.theta_rad - fk0.theta_rad, fk2.phi_rad - fk0.phi_rad], d, rtol=0.03)
