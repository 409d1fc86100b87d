"""The estimator core on a problem with known truth: LM recovers it, and the block
sandwich's 95 % intervals cover it about 95 % of the time, with white and with
correlated noise (where the plain information matrix would be overconfident)."""

from __future__ import annotations

import numpy as np
import pytest

from mrlab.twin.lm import block_sandwich, fd_jacobian, fisher_se, levenberg_marquardt

T = np.linspace(0.0, 10.0, 400)


def _problem(rng, rho: float):
    a, b = 2.0, 3.0
    e = np.zeros(T.size)
    w = rng.standard_normal(T.size) * 0.05
    for i in range(T.size):  # AR(1) noise, correlation rho between neighbours
        e[i] = (rho * e[i - 1] if i else 0.0) + w[i]
    y = a * np.sin(b * T) + e
    return (a, b), (lambda x: x[0] * np.sin(x[1] * T) - y)


@pytest.mark.parametrize("rho", [0.0, 0.8])
def test_sandwich_coverage(rho):
    rng = np.random.default_rng(11)
    hits = np.zeros(2)
    naive = np.zeros(2)
    n = 200
    for _ in range(n):
        truth, fun = _problem(rng, rho)
        res = levenberg_marquardt(fun, np.array([1.5, 2.95]), step=np.full(2, 1e-6), lower=np.full(2, -10.0),
                                  upper=np.full(2, 10.0), max_iter=50, rtol=1e-12, xtol=1e-10)
        assert res.converged
        cov = block_sandwich(fd_jacobian(fun, res.x, res.residual, np.full(2, 1e-7)), res.residual, block=20)
        se = np.sqrt(np.diag(cov))
        hits += np.abs(res.x - np.array(truth)) <= 1.96 * se
        naive += np.abs(res.x - np.array(truth)) <= 1.96 * fisher_se(res.jacobian) * np.std(res.residual)
    cover, naive = hits / n, naive / n
    if rho == 0.0:
        assert np.all(cover >= 0.9) and np.all(cover <= 0.99), cover
    else:  # correlated errors: the sandwich stays near nominal where the information matrix is overconfident
        assert np.all(cover >= 0.8) and np.all(cover > naive + 0.1), (cover, naive)


def test_fisher_se_flags_unreachable_direction():
    j = np.column_stack([np.ones(50), np.ones(50), np.arange(50.0)])  # first two columns identical
    se = fisher_se(j)
    assert np.isinf(se[0]) and np.isinf(se[1]) and np.isfinite(se[2])


def test_box_bounds_hold():
    res = levenberg_marquardt(lambda x: x - 5.0, np.array([0.0]), step=np.array([1e-6]),
                              lower=np.array([-1.0]), upper=np.array([1.0]))
    assert res.x[0] == pytest.approx(1.0)



def test_block_sandwich_marks_a_parameter_without_effect_unknown_not_nan():
    """A zero Jacobian column (a parameter a run does not excite; a nightly twin fit met one:
    pinv's diagonal came out -8e-29 and the variance NaN) gets an infinite variance, the other
    parameters the same variances as without that column."""
    rng = np.random.default_rng(3)
    n = 400
    jac = rng.standard_normal((n, 3))
    r = rng.standard_normal(n)
    ref = block_sandwich(jac, r, block=20)
    with np.errstate(invalid="raise"):
        cov = block_sandwich(np.column_stack([jac[:, 0], np.zeros(n), jac[:, 1:]]), r, block=20)
    v = np.diag(cov)
    assert np.isinf(v[1]) and np.allclose(v[[0, 2, 3]], np.diag(ref), rtol=1e-9)
    assert np.allclose(cov[np.ix_([0, 2, 3], [0, 2, 3])], ref, rtol=1e-9)
