"""Levenberg-Marquardt on an expensive residual function with finite-difference Jacobians,
and the block (cluster-robust) sandwich covariance of its solution. Pure numpy; the
Jacobian's columns are evaluated through a caller-given `map` so they can run in parallel.

Why the sandwich: a twin's residuals are model error as much as noise, and correlated in
time; blocks of consecutive samples make the covariance honest about both."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

Z95 = 1.959964  # the standard normal's two-sided 95 % quantile: every interval of the twin

Residual = Callable[[np.ndarray], np.ndarray]
MapFn = Callable[[Callable[[np.ndarray], np.ndarray], Iterable[np.ndarray]], Iterable[np.ndarray]]


@dataclass
class LMResult:
    x: np.ndarray
    residual: np.ndarray
    jacobian: np.ndarray
    cost: float
    iterations: int
    evaluations: int
    converged: bool
    message: str


def fd_jacobian(fun: Residual, x: np.ndarray, r0: np.ndarray, step: np.ndarray, mapper: MapFn = map) -> np.ndarray:
    """Forward differences, one residual evaluation per column (through `mapper`)."""
    points = []
    for j in range(x.size):
        xj = x.copy()
        xj[j] += step[j]
        points.append(xj)
    cols = list(mapper(fun, points))
    return np.stack([(c - r0) / step[j] for j, c in enumerate(cols)], axis=1)


def levenberg_marquardt(
    fun: Residual,
    x0: np.ndarray,
    *,
    step: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    max_iter: int = 12,
    rtol: float = 1e-4,
    xtol: float = 1e-3,
    mapper: MapFn = map,
    r0: np.ndarray | None = None,
    jac0: np.ndarray | None = None,
) -> LMResult:
    """Minimise 0.5 |fun(x)|^2 within [lower, upper] (steps clipped to the box).

    The Jacobian is taken by finite differences once (or given as `jac0` at x0 with
    `r0`) and then updated by Broyden's rank-one rule after each accepted step; it is
    taken afresh when no step lowers the cost. Each evaluation is a whole simulation, so
    this halves the cost of plain LM on the twin's problems."""
    x = np.clip(np.asarray(x0, float), lower, upper)
    r = fun(x) if r0 is None else r0
    evals = 0 if r0 is not None else 1
    cost = 0.5 * float(r @ r)
    lam = 1e-2
    if jac0 is None:
        jac = fd_jacobian(fun, x, r, step, mapper)
        evals += x.size
    else:
        jac = jac0.copy()
    fresh = True
    msg = "iteration limit reached"
    converged = False
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 (the count is returned)
        g = jac.T @ r
        a = jac.T @ jac
        d = np.maximum(np.diag(a), 1e-12 * max(1.0, float(np.max(np.diag(a)))))
        improved = False
        for _ in range(6):
            try:
                dx = -np.linalg.solve(a + lam * np.diag(d), g)
            except np.linalg.LinAlgError:
                lam *= 10
                continue
            x_new = np.clip(x + dx, lower, upper)
            r_new = fun(x_new)
            evals += 1
            c_new = 0.5 * float(r_new @ r_new)
            if np.isfinite(c_new) and c_new < cost:
                rel = (cost - c_new) / max(cost, 1e-300)
                step_x = x_new - x
                moved = float(np.max(np.abs(step_x)))
                jac = jac + np.outer(r_new - r - jac @ step_x, step_x) / float(step_x @ step_x)
                fresh = False
                x, r, cost = x_new, r_new, c_new
                lam = max(lam / 3.0, 1e-7)
                improved = True
                if rel < rtol or moved < xtol:
                    converged = True
                    msg = f"converged: relative cost change {rel:.2g}, step {moved:.2g}"
                break
            lam *= 8.0
        if converged:
            break
        if not improved:
            if fresh:
                converged = True
                msg = "converged: no step lowers the cost (local minimum at the finite-difference scale)"
                break
            jac = fd_jacobian(fun, x, r, step, mapper)  # the Broyden model went stale: start afresh
            evals += x.size
            fresh = True
            lam = 1e-2
    return LMResult(x, r, jac, cost, it, evals, converged, msg)


def block_sandwich(jac: np.ndarray, r: np.ndarray, block: int) -> np.ndarray:
    """Cluster-robust covariance A^-1 B A^-1 with A = J'J and B = sum over blocks of
    consecutive rows of (J_b' r_b)(J_b' r_b)', small-sample corrected by nb / (nb - k) (k: parameters identified), its
    variances raised to at least the model-based s^2 (J'J)^-1 ones (correlations kept); a
    parameter the residuals do not depend on (zero column) gets an infinite variance, as in
    `fisher_se`, never NaN.
    `jac`, `r` must be ordered in time within each signal (rows of a block belong together)."""
    n, p = jac.shape
    nb = max(1, n // max(1, block))
    scale = np.linalg.norm(jac, axis=0)
    unreached = scale == 0  # the residuals do not depend on it: not identified by this run
    scale = np.where(unreached, 1.0, scale)
    js = jac / scale  # columns of unit norm: parameters of any unit side by side
    a_inv = np.linalg.pinv(js.T @ js)
    meat = np.zeros((p, p))
    for rows in np.array_split(np.arange(n), nb):
        g = js[rows].T @ r[rows]
        meat += np.outer(g, g)
    k = p - int(unreached.sum())  # parameters the run identifies (degrees of freedom)
    corr = nb / max(nb - k, 1)
    cov = a_inv @ meat @ a_inv * corr
    # never more confident than the information with the residuals' variance: with few
    # blocks carrying a parameter's information the block sandwich is biased low
    s2 = float(r @ r) / max(n - k, 1)
    model = np.diag(a_inv) * s2
    have = np.diag(cov)
    want = np.maximum(np.maximum(have, model), 0.0)  # rounding can leave either a hair below 0
    ok = have > 0
    d = np.sqrt(want / np.where(ok, have, 1.0), where=ok, out=np.ones(p))
    cov = cov * np.outer(d, d)
    for i in np.flatnonzero(~ok | unreached):  # no sandwich variance: the model-based one, no correlation known
        cov[i, :] = cov[:, i] = 0.0
        cov[i, i] = np.inf if unreached[i] else want[i]
    return cov / np.outer(scale, scale)


def fisher_se(jac: np.ndarray) -> np.ndarray:
    """Standard errors from the Gauss-Newton information J'J (unit-variance residuals);
    inf for directions the information does not reach."""
    scale = np.linalg.norm(jac, axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    a = (jac / scale).T @ (jac / scale)
    w, v = np.linalg.eigh(a)
    tiny = w <= 1e-12 * max(float(w.max()), 1e-300)
    inv_w = np.where(tiny, 0.0, 1.0 / np.where(tiny, 1.0, w))
    var = (v ** 2) @ inv_w
    reaches_null = (np.abs(v[:, tiny]) > 1e-6).any(axis=1)  # a component along an unreached direction
    var = np.where(reaches_null, np.inf, var)
    return np.sqrt(var) / scale
