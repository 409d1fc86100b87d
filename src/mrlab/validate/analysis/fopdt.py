"""First-order-plus-delay identification in the time domain: the A6/N2 estimator.

Why not spectra: a protocol chirp is one non-stationary sweep. Welch averaging over
windowed segments puts the band edges in the tapered ends of the segments (biased |H|
with coherence still ~1); one window over the whole record instead leaks the start and
stop transients into every bin. An output-error fit in the time domain has neither
problem: it simulates gain * e^{-s delay} / (1 + s / (2 pi pole)) on the logged input,
with its initial state, and least-squares the logged output sample by sample. It is
unbiased under white output noise, works for any excitation (linear or log sweeps, any
band, band-limited noise), and is restricted by construction to the band the input
actually excites; the caller measures that band (`excitation`) to gate the result.

Both signals are first block-averaged to ~50 x the excited band's top (the same linear
filter on input and output, so the relation between them is unchanged); the delay is
split into whole samples and a 4-tap Lagrange fractional delay; the lag is discretised
by first-order hold. Gain, offset and the initial transient enter linearly and are
solved for at each (pole, delay) (variable projection), so the search is 2-D: a coarse
grid, then Levenberg-Marquardt (on a coarser copy first for long records). Standard
errors come from the Jacobian with a batch-means sandwich, so correlated residuals
(model mismatch) widen them."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mrlab.validate.analysis.timebase import _as_1d


@dataclass(frozen=True)
class TimeFit:
    """y ~ gain * lag(x(t - delay)) + offset. `vaf` = 1 - residual / output variance;
    `pole_rel_se` is the standard error of ln(pole) (a relative error), `delay_se_s`
    that of the delay; `at_bound` names parameters stuck at their search bounds."""

    gain: float
    pole_hz: float
    delay_s: float
    offset: float
    vaf: float
    rms_residual: float
    pole_rel_se: float
    delay_se_s: float
    at_bound: tuple[str, ...]
    rate_hz: float
    n: int


def block_mean(v: np.ndarray, q: int) -> np.ndarray:
    """Means of consecutive blocks of q samples (the tail that does not fill one is dropped)."""
    nb = v.size // q
    return v[: nb * q].reshape(nb, q).mean(axis=1) if q > 1 else v


def _lagrange(d: np.ndarray) -> np.ndarray:
    """Taps (rows of 4) of the cubic Lagrange fractional delay for delays d in [1, 2)."""
    d = np.asarray(d, dtype=np.float64)[:, None]
    j = np.arange(4.0)
    taps = np.ones((d.shape[0], 4))
    for m in range(4):
        f = np.where(j == m, 1.0, (d - m) / np.where(j == m, 1.0, j - m))
        taps *= f
    return taps


def delayed(v: np.ndarray, delay_samples: np.ndarray | float) -> np.ndarray:
    """v(n - D) for each real D (rows): whole samples by index, the rest by a cubic
    Lagrange fractional delay (4 taps, delay in [1, 2)); ends held at their values."""
    dd = np.atleast_1d(np.asarray(delay_samples, dtype=np.float64))
    k = np.floor(dd).astype(np.int64) - 1
    taps = _lagrange(dd - k)
    n = v.size
    pad = int(np.abs(k).max()) + 4
    vp = np.concatenate([np.full(pad, v[0]), v, np.full(pad, v[-1])])
    out = np.empty((dd.size, n))
    for r in range(dd.size):
        a = pad - int(k[r])
        row = taps[r, 0] * vp[a : a + n]
        for j in range(1, 4):
            row += taps[r, j] * vp[a - j : a - j + n]
        out[r] = row
    return out if np.ndim(delay_samples) else out[0]


def lag(u: NDArray[np.float64], pole_hz: float, rate_hz: float) -> NDArray[np.float64]:
    """u (rows) through 1 / (1 + s / (2 pi pole)), first-order-hold exact, each row
    starting at rest at its first value."""
    ah = 2 * np.pi * pole_hz / rate_hz
    em = math.expm1(-ah)
    e = em + 1.0
    b0, b1 = (ah + em) / ah, (-em - ah * e) / ah
    zi = (1.0 - b0) * u[..., :1]  # steady state at u[0]: y = u[0]
    from scipy import (
        signal as sps,  # deferred: start-up time (issue 19), loads scipy only when used; lazy (start-up time)
    )
    y: NDArray[np.float64] = sps.lfilter([b0, b1], [1.0, -e], u, axis=-1, zi=zi)[0]
    return y


class _Problem:
    """The variable-projection residual of one (input, output) pair at one rate."""

    def __init__(self, x: np.ndarray, y: np.ndarray, rate_hz: float) -> None:
        self.x, self.y, self.fs = x, y, rate_hz
        self.t = np.arange(x.size) / rate_hz
        self.scale = float(np.std(y)) or 1.0

    def solve_many(self, ln_pole: float, delays_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(linear coefficients [gain, offset, transient] per delay, residuals / std(y))."""
        p = math.exp(ln_pole)
        u = lag(delayed(self.x, np.asarray(delays_s) * self.fs), p, self.fs)  # (R, n)
        tr = np.exp(-2 * np.pi * p * self.t)
        n = self.t.size
        # normal equations of [u, 1, tr] per row
        # einsum, not @: BLAS matrix-vector products thread badly on a shared machine
        su, sut, suu = u.sum(1), np.einsum("ij,j->i", u, tr), np.einsum("ij,ij->i", u, u)
        st, stt = tr.sum(), float(np.einsum("i,i->", tr, tr))
        g = np.empty((u.shape[0], 3, 3))
        g[:, 0, 0], g[:, 0, 1], g[:, 0, 2] = suu, su, sut
        g[:, 1, 0], g[:, 1, 1], g[:, 1, 2] = su, n, st
        g[:, 2, 0], g[:, 2, 1], g[:, 2, 2] = sut, st, stt
        ty = float(np.einsum("i,i->", tr, self.y))
        rhs = np.stack([np.einsum("ij,j->i", u, self.y), np.full(u.shape[0], self.y.sum()), np.full(u.shape[0], ty)], axis=1)
        g += np.eye(3) * 1e-12 * np.trace(g, axis1=1, axis2=2)[:, None, None]
        c = np.linalg.solve(g, rhs[..., None])[..., 0]
        fit = c[:, :1] * u + c[:, 1:2] + c[:, 2:3] * tr
        return c, (self.y - fit) / self.scale

    def solve(self, ln_pole: float, delay_s: float) -> tuple[np.ndarray, np.ndarray]:
        c, r = self.solve_many(ln_pole, np.array([delay_s]))
        return c[0], r[0]

    def resid(self, th: np.ndarray) -> np.ndarray:
        return self.solve(th[0], th[1])[1]

    def jac(self, th: np.ndarray) -> np.ndarray:
        """Central differences with absolute steps (1e-4 in ln pole, 1 % of a sample in
        delay): scipy's relative steps vanish at a delay of exactly 0."""
        h = np.array([1e-4, 0.01 / self.fs])
        cols = []
        for i in range(2):
            e = np.zeros(2)
            e[i] = h[i]
            cols.append((self.resid(th + e) - self.resid(th - e)) / (2 * h[i]))
        return np.column_stack(cols)


def _levenberg_marquardt(prob: _Problem, th: np.ndarray, lo: np.ndarray, hi: np.ndarray, *,
                         max_iter: int = 40) -> np.ndarray:
    """Minimise |prob.resid(th)|^2 over the 2 parameters within [lo, hi]: damped
    Gauss-Newton with forward-difference Jacobians (3 residual evaluations a step)."""
    h = np.array([1e-4, 0.01 / prob.fs])
    r = prob.resid(th)
    cost = float(np.einsum("i,i->", r, r))
    lam = 1e-3
    for _ in range(max_iter):
        jac = np.column_stack([(prob.resid(th + np.eye(2)[i] * h[i]) - r) / h[i] for i in range(2)])
        a = np.einsum("ni,nj->ij", jac, jac)
        g = np.einsum("ni,n->i", jac, r)
        improved = False
        while lam < 1e8:
            step = np.linalg.solve(a + lam * np.diag(np.diag(a) + 1e-30), -g)
            cand = np.clip(th + step, lo, hi)
            rc = prob.resid(cand)
            cc = float(np.einsum("i,i->", rc, rc))
            if cc < cost:
                improved = True
                break
            lam *= 4.0
        if not improved:
            break
        done = cost - cc <= 1e-7 * cost or np.all(np.abs(cand - th) <= np.array([1e-4, 1e-5]))
        th, r, cost, lam = cand, rc, cc, max(lam / 3.0, 1e-9)
        if done:
            break
    return th


def _sandwich_se(jac: NDArray[np.float64], r: NDArray[np.float64], block: int) -> NDArray[np.float64]:
    """Standard errors of the parameters robust to correlated residuals (model mismatch,
    coloured noise): (J'J)^-1 M (J'J)^-1 with M summed over blocks of `block` samples of
    (J_b' r_b)(J_b' r_b)' (batch-means HAC); reduces to sigma^2 (J'J)^-1 for white noise."""
    nb = max(1, r.size // block)
    jr = jac[: nb * block] * r[: nb * block, None]
    g = jr.reshape(nb, block, -1).sum(axis=1)
    meat = g.T @ g
    try:
        bread = np.linalg.inv(np.einsum("ni,nj->ij", jac, jac))
    except np.linalg.LinAlgError:
        return np.full(jac.shape[1], math.inf)
    se: NDArray[np.float64] = np.sqrt(np.clip(np.diag(bread @ meat @ bread), 0, None))
    return se


def fit_fopdt_time(
    x: np.ndarray,
    y: np.ndarray,
    rate_hz: float,
    *,
    f_lo_hz: float,
    f_hi_hz: float,
    pole_bounds_hz: tuple[float, float] = (0.01, 100.0),
    delay_bounds_s: tuple[float, float] = (-0.25, 1.0),
) -> TimeFit:
    """Fit gain, pole, delay (and offset, initial transient) of y against input x, both
    uniformly sampled at rate_hz; f_lo_hz..f_hi_hz is the band x excites (it sets the
    decimation and the start grid, not a filter). See the module docstring."""
    xv, yv = _as_1d("x", x, finite=True), _as_1d("y", y, finite=True)
    if xv.shape != yv.shape:
        raise ValueError(f"x and y differ in length: {xv.size} vs {yv.size}")
    if not rate_hz > 0:
        raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
    if not 0 < f_lo_hz < f_hi_hz:
        raise ValueError(f"need 0 < f_lo_hz < f_hi_hz, got {f_lo_hz}, {f_hi_hz}")
    p_lo, p_hi = pole_bounds_hz
    d_lo, d_hi = delay_bounds_s
    q = max(1, int(rate_hz // (50 * f_hi_hz)))
    fs = rate_hz / q
    prob = _Problem(block_mean(xv, q), block_mean(yv, q), fs)
    if prob.x.size < 50:
        raise ValueError(f"fit_fopdt_time needs at least 50 samples at {fs:.3g} Hz, got {prob.x.size}")
    # start: a coarse grid on a coarser copy (~5 x the band's top, at most ~4000 samples,
    # never below 3 x the band's top)
    q2 = max(1, int(fs // (5 * f_hi_hz)), math.ceil(prob.x.size / 4000))
    q2 = max(1, min(q2, int(fs // (3 * f_hi_hz))))
    coarse = _Problem(block_mean(prob.x, q2), block_mean(prob.y, q2), fs / q2)
    poles = np.geomspace(max(p_lo, f_lo_hz / 10), min(p_hi, f_hi_hz * 30), 14)
    step = min(0.05, 0.15 / f_hi_hz)
    delays = np.arange(d_lo, d_hi + step / 2, step)
    best = (math.inf, 0.0, 0.0)
    for lp in np.log(poles):
        _, r = coarse.solve_many(lp, delays)
        cost = np.einsum("ij,ij->i", r, r)
        i = int(np.argmin(cost))
        if cost[i] < best[0]:
            best = (float(cost[i]), float(lp), float(delays[i]))
    lo = np.array([math.log(p_lo), d_lo])
    hi = np.array([math.log(p_hi), d_hi])
    th0 = np.clip([best[1], best[2]], lo + 1e-9, hi - 1e-9)
    # long records: converge on a copy of at most ~6000 samples (>= 10 x the band's top),
    # then polish at the full fit rate
    q3 = min(max(1, math.ceil(prob.x.size / 6000)), max(1, int(fs // (10 * f_hi_hz))))
    if q3 > 1:
        mid = _Problem(block_mean(prob.x, q3), block_mean(prob.y, q3), fs / q3)
        th0 = _levenberg_marquardt(mid, th0, lo, hi, max_iter=12)
    th = _levenberg_marquardt(prob, th0, lo, hi, max_iter=40 if q3 == 1 else 4)
    ln_p, dl = (float(v) for v in th)
    c, r = prob.solve(ln_p, dl)
    n = r.size
    rss = float(np.einsum("i,i->", r, r))
    se = _sandwich_se(prob.jac(th), r, max(8, int(math.ceil(fs / f_lo_hz))))
    bound = tuple(name for name, v, a, b, tol in (("pole", ln_p, lo[0], hi[0], 0.01), ("delay", dl, lo[1], hi[1], 1e-3))
                  if v - a < tol or b - v < tol)
    var_y = float(np.var(prob.y)) * n / prob.scale**2
    return TimeFit(
        gain=float(c[0]), pole_hz=math.exp(ln_p), delay_s=dl, offset=float(c[1]),
        vaf=1.0 - rss / var_y if var_y > 0 else 0.0,
        rms_residual=math.sqrt(rss / n) * prob.scale,
        pole_rel_se=float(se[0]), delay_se_s=float(se[1]), at_bound=bound, rate_hz=fs, n=n,
    )
