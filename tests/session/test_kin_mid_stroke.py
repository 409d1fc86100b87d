"""SessionKinematics takes displacements from mid-stroke (as on /slave/actuators) and
converts them with the kinematics helpers only: results equal `forward` at the absolute
strokes, bit for bit, on a grid over the stroke box."""

from __future__ import annotations

import numpy as np

from mrlab.kinematics import absolute_stroke, displacement_from_mid, forward, stroke_limits
from mrlab.session.kin import H_M, SessionKinematics


def test_session_kinematics_uses_the_mid_stroke_helpers():
    sk = SessionKinematics()
    lo, hi = (displacement_from_mid(v) for v in stroke_limits())
    g = np.linspace(lo + 2 * H_M, hi - 2 * H_M, 9)
    for a in g:
        for b in g:
            a, b = float(a), float(b)
            fk = forward(absolute_stroke(a), absolute_stroke(b))
            assert sk.forward(a, b) == (float(fk.theta_rad), float(fk.phi_rad))
            (th, ph), j = sk.angles_and_jacobian(a, b)
            assert (th, ph) == sk.forward(a, b)
            # the steps are taken on the absolute carriage position
            up = forward(absolute_stroke(a) + H_M, absolute_stroke(b))
            dn = forward(absolute_stroke(a) - H_M, absolute_stroke(b))
            assert j[1, 0] == (float(up.phi_rad) - float(dn.phi_rad)) / (2 * H_M)
