"""Profile estimate of a breakaway (stiction) force, where a gradient fit cannot work.

Why: the run's data depend on a seal's breakaway force through discrete events (each stuck
slave slips when its drive reaches it), so the residual is a staircase in that parameter,
and under a compliant drive (an operator's hand, which only pushes as hard as it takes) it
has a cliff just above the truth: a larger breakaway holds the slave where the record shows
it moving. Finite differences there are noise. Instead: scan the parameter on a log grid
(refined twice around the best point) with the other parameters held, take the minimum,
and give the interval the likelihood-ratio way, with a quasi-likelihood dispersion from
time blocks (correlated residuals and model error widen it). Pure numpy."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from mrlab.twin.lm import Z95

COARSE_POINTS = 14   # log grid from the lower bound to the upper one
FINE_POINTS = 7      # per refinement, across one grid step either side of the best point
REFINEMENTS = 2
EDGE_BISECTIONS = 3  # each interval edge is bisected between its last accepted and first rejected point

Evaluate = Callable[[Iterable[float]], list[np.ndarray]]  # values -> residual vectors (whitened, offsets profiled)


@dataclass
class ProfileResult:
    """The scanned minimum `value` and its 95 % interval [lo, hi]; `lo_at_bound`/`hi_at_bound`
    say the interval reached the scan's end (the data do not bound it on that side)."""

    value: float
    lo: float
    hi: float
    lo_at_bound: bool
    hi_at_bound: bool
    evaluations: int
    cost: float
    costs: dict[float, float] = field(default_factory=dict)  # every value scanned -> its cost (restricted rows)


def _accept(r: np.ndarray, r_best: np.ndarray, block: int) -> bool:
    """Is a residual vector `r` compatible with the best one at 95 %? The cost increase D
    against z^2 phi, phi the blocked variance of the score along the change over its
    model-based value (1 for white residuals of a correct model; more with correlated ones)."""
    delta = r - r_best
    d2 = float(delta @ delta)
    if d2 == 0.0:
        return True
    cost_increase = float(r @ r - r_best @ r_best)
    n = r.size
    nb = max(1, n // max(1, block))
    score = np.array([float(delta[rows] @ r_best[rows]) for rows in np.array_split(np.arange(n), nb)])
    phi = max(1.0, float(score @ score) / d2 * nb / max(nb - 1, 1))
    return cost_increase <= Z95 ** 2 * phi


def profile_scan(evaluate: Evaluate, lower: float, upper: float, block: int, keep: np.ndarray | None = None) -> ProfileResult:
    """Minimise |r(v)|^2 over v in [lower, upper] by grid refinement in log v; the interval
    from `_accept`. `keep`: the residual rows the parameter can change (others are left
    out of the comparison, where they are equal anyway); `block`: rows per time block, in
    the order `evaluate` returns them."""
    if not (0 < lower < upper and math.isfinite(upper)):
        raise ValueError(f"profile_scan: need 0 < lower < upper, got {lower!r}, {upper!r}")
    res: dict[float, np.ndarray] = {}

    def run(values: Iterable[float]) -> None:
        todo = [float(v) for v in values if float(v) not in res]
        for v, r in zip(todo, evaluate(todo)):
            res[v] = (r if keep is None else r[keep]).astype(np.float64)

    def cost(v: float) -> float:
        r = res[v]
        return float(r @ r) if np.all(np.isfinite(r)) else math.inf

    lu, uu = math.log(lower), math.log(upper)
    grid = np.exp(np.linspace(lu, uu, COARSE_POINTS))
    grid[0], grid[-1] = lower, upper
    run(grid)
    width = (uu - lu) / (COARSE_POINTS - 1)
    for _ in range(REFINEMENTS):
        best = min(res, key=cost)
        b = math.log(best)
        pts = np.exp(np.linspace(max(lu, b - width), min(uu, b + width), FINE_POINTS))
        run(pts)
        width *= 2.0 / (FINE_POINTS - 1)
    best = min(res, key=cost)
    r_best = res[best]
    ok = {v: np.all(np.isfinite(res[v])) and _accept(res[v], r_best, block) for v in res}

    def edge(direction: int) -> tuple[float, bool]:
        vals = sorted(res)
        i = vals.index(best)
        while 0 <= i + direction < len(vals) and ok[vals[i + direction]]:
            i += direction
        if not 0 <= i + direction < len(vals):
            return vals[i], True  # accepted up to the scan's end
        inside, outside = vals[i], vals[i + direction]
        for _ in range(EDGE_BISECTIONS):
            mid = math.sqrt(inside * outside)
            run([mid])
            ok[mid] = bool(np.all(np.isfinite(res[mid])) and _accept(res[mid], r_best, block))
            if ok[mid]:
                inside = mid
            else:
                outside = mid
        return outside, False  # the first value rejected: the interval errs wide

    lo, lo_b = edge(-1)
    hi, hi_b = edge(+1)
    return ProfileResult(best, lo, hi, lo_b, hi_b, len(res), cost(best), {v: cost(v) for v in sorted(res)})
