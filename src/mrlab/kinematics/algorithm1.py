"""The paper's Algorithm 1: gamma0 by BFGS with a strong-Wolfe line search, one target.

f(gamma0) = e(gamma0)^2, e the rail-1 closure residual for needle angles (alpha, beta)
(the paper's squared p_y difference of frame A). In one dimension the BFGS update is the
secant step; H_0 comes from a first secant pair (Algorithm 1, line 4). Kept scalar and
plain on purpose: it is the reference the batched solver and scipy are checked against.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mrlab.kinematics.fk import axis_from_angles, forward
from mrlab.kinematics.geometry import Geometry, load_geometry
from mrlab.kinematics.ik import _unreachable, residual_gamma0

_C1, _C2 = 1e-4, 0.9
_FG = Callable[[float], tuple[float, float]]  # x -> (f(x), f'(x))


@dataclass(frozen=True)
class Algorithm1Result:
    gamma0_rad: float
    residual_m: float  # e at the solution
    iterations: int
    converged: bool


def _objective(alpha: float, beta: float, g: Geometry) -> tuple[Callable[[float], float], _FG]:
    def e(x: float) -> float:
        return float(residual_gamma0(alpha, beta, x, g)[0])

    def f_and_grad(x: float) -> tuple[float, float]:
        h = 1e-6
        ex = e(x)
        de = (e(x + h) - e(x - h)) / (2 * h)
        return ex * ex, 2.0 * ex * de

    return e, f_and_grad


def _zoom(fg: _FG, x: float, p: float, f0: float, d0: float, lo: float, hi: float, flo: float) -> float:
    for _ in range(60):
        a = 0.5 * (lo + hi)
        fa, ga = fg(x + a * p)
        if fa > f0 + _C1 * a * d0 or fa >= flo:
            hi = a
        else:
            da = ga * p
            if abs(da) <= -_C2 * d0:
                return a
            if da * (hi - lo) >= 0:
                hi = lo
            lo, flo = a, fa
    return 0.5 * (lo + hi)


def wolfe_step(fg: _FG, x: float, p: float, f0: float, g0: float, a_max: float = 64.0) -> float:
    """Step length satisfying the strong Wolfe conditions (Nocedal & Wright Alg. 3.5)."""
    d0 = g0 * p
    a_prev, f_prev, a = 0.0, f0, 1.0
    for i in range(60):
        fa, ga = fg(x + a * p)
        if fa > f0 + _C1 * a * d0 or (i > 0 and fa >= f_prev):
            return _zoom(fg, x, p, f0, d0, a_prev, a, f_prev)
        da = ga * p
        if abs(da) <= -_C2 * d0:
            return a
        if da >= 0:
            return _zoom(fg, x, p, f0, d0, a, a_prev, fa)
        a_prev, f_prev, a = a, fa, min(2.0 * a, a_max)
    return a


def solve_gamma0(
    alpha_rad: float,
    beta_rad: float,
    *,
    geometry: Geometry | None = None,
    gamma0_start_rad: float = 0.0,
    tol: float = 1e-13,
    max_iter: int = 100,
) -> Algorithm1Result:
    """Minimise f(gamma0) = e^2 by BFGS + Wolfe from gamma0 = 0 (the paper's start)."""
    g = geometry or load_geometry()
    e, fg = _objective(float(alpha_rad), float(beta_rad), g)
    x = float(gamma0_start_rad)
    f, grad = fg(x)
    probe = 1e-4  # line 4: H_0 = y's / y'y from a first secant pair
    _, grad_p = fg(x + probe)
    y = grad_p - grad
    h_inv = probe / y if y * probe > 0 else 1.0
    k = 0
    while k < max_iter and abs(e(x)) > tol:
        p = -h_inv * grad
        if p * grad >= 0:  # not a descent direction: reset the inverse Hessian
            h_inv, p = 1.0, -grad
        a = wolfe_step(fg, x, p, f, grad)
        x_new = x + a * p
        f_new, grad_new = fg(x_new)
        s, y = x_new - x, grad_new - grad
        if s * y > 0:
            rho = 1.0 / (y * s)
            h_inv = (1 - rho * s * y) ** 2 * h_inv + rho * s * s
        x, f, grad = x_new, f_new, grad_new
        k += 1
        if abs(s) < 1e-16:
            break
    res = e(x)
    return Algorithm1Result(x, res, k, abs(res) <= max(tol, 1e-11))


def inverse_paper(theta_rad: float, phi_rad: float, *, geometry: Geometry | None = None) -> tuple[float, float]:
    """(q1, q2) for one needle pose (theta, phi) by Algorithm 1, then closed form.

    Raises Unreachable (naming the nearest reachable pose) when Algorithm 1 finds no
    closure or the strokes fall outside the rails."""
    g = geometry or load_geometry()
    theta, phi = float(theta_rad), float(phi_rad)
    if not (math.isfinite(theta) and math.isfinite(phi)):
        raise ValueError("theta_rad and phi_rad must be finite")
    n = axis_from_angles(np.array(theta), np.array(phi))
    alpha = math.atan2(-n[1], n[2])
    beta = math.atan2(n[0], math.hypot(n[1], n[2]))
    sol = solve_gamma0(alpha, beta, geometry=g)
    _, q1, q2 = residual_gamma0(alpha, beta, sol.gamma0_rad, g)
    q1, q2 = float(q1), float(q2)
    lo, hi = g.stroke_min_m - 1e-12, g.stroke_max_m + 1e-12
    ok = sol.converged and n[2] > 1e-3 and all(math.isfinite(v) and lo <= v <= hi for v in (q1, q2))
    if ok:  # the closure could sit on the other assembly branch: check with the FK
        ok = float(np.dot(-forward(q1, q2, geometry=g).needle_dir, n)) > 1.0 - 1e-15
    if not ok:
        raise _unreachable(n[None, :], np.array([True]), g, "theta_rad/phi_rad", ())
    return q1, q2
