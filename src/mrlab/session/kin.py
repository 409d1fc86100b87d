"""The kinematics the C3 angle compensation needs, in the session's coordinates (actuator
displacements from mid-stroke, as on /slave/actuators): needle angles and their Jacobian
d(theta, phi)/d(q1, q2), from `mrlab.kinematics.forward` in one vectorised call (central
differences, h = 10 um: the angles are smooth over the rails, truncation ~h^2)."""

from __future__ import annotations

import numpy as np

from mrlab.kinematics import absolute_stroke, forward, forward_from_mid

H_M = 1e-5


class SessionKinematics:
    def __init__(self) -> None:
        forward_from_mid(0.0, 0.0)  # load the geometry now, not in the loop

    def angles_and_jacobian(self, q1_m: float, q2_m: float) -> tuple[tuple[float, float], np.ndarray]:
        """((theta, phi), J 2x2) at displacements (q1, q2) from mid-stroke."""
        # absolute strokes first, then the steps: h is added to the carriage position
        q1 = absolute_stroke(q1_m) + np.array([0.0, H_M, -H_M, 0.0, 0.0])
        q2 = absolute_stroke(q2_m) + np.array([0.0, 0.0, 0.0, H_M, -H_M])
        fk = forward(q1, q2)
        th, ph = np.unwrap(fk.theta_rad), fk.phi_rad
        j = np.array([[th[1] - th[2], th[3] - th[4]], [ph[1] - ph[2], ph[3] - ph[4]]]) / (2 * H_M)
        return (float(th[0]), float(ph[0])), j

    def forward(self, q1_m: float, q2_m: float) -> tuple[float, float]:
        fk = forward_from_mid(q1_m, q2_m)
        return float(fk.theta_rad), float(fk.phi_rad)
