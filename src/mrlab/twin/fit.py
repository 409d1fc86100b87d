"""Fit the simulator's physical parameters to a recorded run (the rig's digital twin).

Physical parameters are estimated in log space (positive, scale-free) by Levenberg-
Marquardt on the twin's forward model (`forward.predict`); sensor offsets (line pressure, slave
position) are linear and profiled out at every evaluation (variable projection), the IMU
bias is the mean of IMU minus forward kinematics. Intervals are 95 % from a block
sandwich covariance. A parameter the run does not excite (its axis does not move, or its
interval spans more than a factor `MAX_CI_FACTOR`) is reported unidentifiable, held at
its nominal value, and given no number."""

from __future__ import annotations

import math
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mrlab.signals import RunSignals
from mrlab.sim import kernel as K
from mrlab.sim.parameters import SimParameters, load_parameters
from mrlab.sim.params import line_geometry
from mrlab.twin import forward as M
from mrlab.twin.lm import Z95, block_sandwich, fd_jacobian, fisher_se, levenberg_marquardt
from mrlab.twin.params import AXIS_SECTION, BREAKAWAY, BY_NAME, LINE_AXES, PHYSICAL, nominal, with_values
from mrlab.twin.problem import FIT_RATE_HZ, MIN_TRAVEL_M, Problem, eval_worker, init_worker, mapper, signal_name
from mrlab.twin.profile import profile_scan

MAX_CI_FACTOR = 2.0          # a 95 % interval wider than x/2 .. x*2 is not an estimate
BLOCK_S = 2.0                # sandwich blocks (shorter on short runs, never below MIN_BLOCK_S)
MIN_BLOCK_S = 0.25
BLOCKS_PER_PARAMETER = 4     # the sandwich needs many more blocks than parameters
LOG_STEP = 0.03              # finite-difference step in log space (3 %: friction is non-smooth)
LOG_BOUND = math.log(20.0)   # estimates stay within x/20 .. x*20 of nominal
# The twin's resolution: it replays sampled, quantised master positions and models the
# stroke-average friction, so no 95 % interval of a physical parameter is narrower than
# +-2 % (docs/accuracy-twin.md measures the coverage this gives).
MODEL_FLOOR_SE_LOG = math.log(1.02) / Z95


@dataclass
class Estimate:
    """One fitted quantity: value with 95 % interval [lo, hi] in `unit`, or, when not
    identifiable from the run, value None and the reason."""

    name: str
    unit: str
    nominal: float | None
    value: float | None = None
    lo: float | None = None
    hi: float | None = None
    se: float | None = None          # standard error (log space for physical parameters)
    identifiable: bool = True
    reason: str = ""
    kind: str = "physical"           # physical | offset | derived

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass
class FitResult:
    estimates: list[Estimate]
    params: SimParameters               # the simulator parameters with every identified value set
    offsets: dict[str, float]       # signal -> additive sensor offset (SI)
    rms: dict[str, float]           # signal -> RMS residual after the fit (SI)
    iterations: int
    evaluations: int
    converged: bool
    message: str
    elapsed_s: float
    n_residuals: int
    protocol: str | None
    details: dict[str, Any] = field(default_factory=dict)

    def by_name(self) -> dict[str, Estimate]:
        return {e.name: e for e in self.estimates}

    def to_dict(self) -> dict[str, Any]:
        return {"estimates": [e.to_dict() for e in self.estimates], "offsets": self.offsets, "rms": self.rms,
                "iterations": self.iterations, "evaluations": self.evaluations, "converged": self.converged,
                "message": self.message, "elapsed_s": self.elapsed_s, "n_residuals": self.n_residuals,
                "protocol": self.protocol, "details": self.details}


def _excited(inputs: M.RunInputs, names: tuple[str, ...]) -> tuple[list[str], dict[str, str]]:
    moved = inputs.moved_m
    keep, refused = [], {}
    for n in names:
        axes = BY_NAME[n].axes
        idx = [LINE_AXES.index(a) for a in axes]
        travel = max(moved[i] for i in idx)
        if travel < MIN_TRAVEL_M:
            refused[n] = (f"not excited: the run moves no master on {'/'.join(axes)} "
                          f"(travel {travel * 1e3:.3g} mm < {MIN_TRAVEL_M * 1e3:g} mm); held at its nominal value")
        elif not any(np.all(np.isfinite(inputs.slave_m[:, i])) for i in idx if moved[i] >= MIN_TRAVEL_M):
            refused[n] = f"not observed: the run logs no slave position on a moving {'/'.join(axes)} axis"
        else:
            keep.append(n)
    return keep, refused


def fit_run(
    run: RunSignals,
    *,
    params: SimParameters | None = None,
    names: tuple[str, ...] | None = None,
    workers: int = 1,
    max_iter: int = 10,
) -> FitResult:
    """Estimate the physical parameters and sensor offsets of the rig that recorded `run`.

    `names`: which parameters to try (default: every one in `twin.params.PHYSICAL`);
    `workers` > 1 evaluates the finite-difference columns in that many processes."""
    t0 = time.perf_counter()
    base = params if params is not None else load_parameters()
    inputs = M.run_inputs(run, base)
    names = tuple(names) if names is not None else tuple(p.name for p in PHYSICAL)
    unknown = [n for n in names if n not in BY_NAME]
    if unknown:
        raise ValueError(f"unknown twin parameters {unknown}; known: {', '.join(BY_NAME)}")
    keep, refused = _excited(inputs, names)
    nom = nominal(base, names)
    prob = Problem(inputs, base)
    pool = None
    if workers > 1 and keep:
        # forked workers inherit the problem (the run's arrays) without pickling it
        pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork"),
                                   initializer=init_worker, initargs=(prob,))
    smooth = tuple(n for n in keep if n not in BREAKAWAY)
    breakaway = tuple(n for n in keep if n in BREAKAWAY)
    try:
        est, fitted, raw, r, lm = _fit(prob, smooth, refused, nom, pool, max_iter)
        n_lm = len(est)  # the covariance's physical rows (the offsets follow them)
        if breakaway:
            est, fitted, raw, r, lm, n_lm = _fit_breakaways(prob, smooth, breakaway, refused, nom, pool, max_iter,
                                                            est, fitted, raw, r, lm)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    estimates = [est[n] for n in names if n in est]
    estimates += [Estimate(n, BY_NAME[n].unit, nom[n], identifiable=False, reason=refused[n])
                  for n in names if n in refused]
    offsets = prob.offsets(raw)
    estimates += [_offset_estimate(s, v, prob, lm.get("cov"), n_lm) for s, v in offsets.items()]
    estimates += _imu_bias(run)
    estimates += _derived(fitted, est, inputs)
    lm.pop("cov", None)
    breakaway_info = lm.pop("breakaway", {})
    return FitResult(estimates, fitted, offsets, _rms(prob, r), lm["iterations"], lm["evaluations"], lm["converged"],
                     lm["message"], time.perf_counter() - t0, prob.n * len(prob.signals), inputs.protocol,
                     {"workers": workers, "signals": [signal_name(k, i) for k, i in prob.signals],
                      "sigma": {signal_name(k, i): float(s) for (k, i), s in zip(prob.signals, prob.sigma)},
                      "fit_rate_hz": FIT_RATE_HZ, "block_s": BLOCK_S, "duration_s": float(inputs.t_s[-1]),
                      "breakaway": breakaway_info})


def _fit_breakaways(prob: Problem, smooth, breakaway, refused, nom, pool, max_iter, est, fitted, raw, r, lm):
    """Each breakaway force by a profile scan (`twin.profile`) with the others held at their
    fit; where it moves off the value the LM fit held, the LM fit is redone with it (warm)
    and the scan repeated. Returns _fit's tuple and the count of LM-fitted parameters."""
    floor_h = Z95 * MODEL_FLOOR_SE_LOG
    scans: dict[str, Any] = {}
    for _ in range(2):
        moved = False
        for n in breakaway:
            lm_names = tuple(est)
            u_lm = np.array([math.log(float(est[k].value)) for k in lm_names])
            lower = float(getattr(fitted, BREAKAWAY[n]))
            upper = nom[n] * math.exp(LOG_BOUND)
            if not upper > lower:
                refused[n] = f"not identifiable: its sliding friction ({lower:.3g}) is above the scan's upper end; held at its nominal value"
                continue
            rows = _rows_of(prob, BY_NAME[n].axes)
            block = max(1, int(round((_block_s(prob, len(lm_names) + 1) or MIN_BLOCK_S) * FIT_RATE_HZ)))
            fixed = {k: v for k, v in prob.fixed.items() if k != n}
            names_n = lm_names + (n,)

            def evaluate(values, names_n=names_n, u_lm=u_lm, fixed=fixed):
                pts = [np.append(u_lm, math.log(v)) for v in values]
                if pool is None:
                    return [prob.profile(prob.raw(u, names_n, fixed)) for u in pts]
                return list(pool.map(eval_worker, [(names_n, u, fixed) for u in pts]))

            res = profile_scan(evaluate, lower, upper, block * (rows.size // prob.n), keep=rows)  # rows per time block
            scans[n] = res
            lm["evaluations"] += res.evaluations
            held = prob.fixed.get(n, nom[n])
            if abs(math.log(res.value / held)) > floor_h:
                moved = True
            prob.fixed[n] = res.value
        if not moved:
            break
        fresh: dict[str, str] = {}
        start = {k: float(e.value) for k, e in est.items() if e.value is not None}
        ev, it = lm["evaluations"], lm["iterations"]
        est, fitted, raw, r, lm = _fit(prob, smooth, fresh, nom, pool, max_iter, start=start)
        lm["evaluations"] += ev
        lm["iterations"] += it
        for k in smooth:
            refused.pop(k, None)
        refused.update(fresh)
    n_lm = len(est)
    prob.names = tuple(est)
    u = np.array([math.log(float(e.value)) for e in est.values()])
    for n, res in scans.items():
        # the twin fits the stroke-average friction; a breakaway found from a few slip events
        # at stroke positions it does not know carries the seal's variation along the stroke
        ripple_sd = float(prob.base[AXIS_SECTION[BY_NAME[n].axes[0]]]["ripple"]) * K.RIPPLE_SD_PER_AMPLITUDE
        e = _breakaway_estimate(n, res, nom[n], Z95 * math.hypot(MODEL_FLOOR_SE_LOG, ripple_sd))
        if e.identifiable:
            est[n] = e
        else:
            refused[n] = e.reason
            prob.fixed[n] = nom[n]
    raw = prob.raw(u)
    lm["evaluations"] += 1
    lm["breakaway"] = {n: {"method": "profile scan (twin.profile)", "scanned_n": [min(res.costs), max(res.costs)],
                           "evaluations": res.evaluations, "minimum": res.value, "interval_before_floor": [res.lo, res.hi],
                           "reaches_scan_end": [res.lo_at_bound, res.hi_at_bound]} for n, res in scans.items()}
    return est, with_values(prob.base, {**prob.fixed, **prob.values(u)}), raw, prob.profile(raw), lm, n_lm


def _rows_of(prob: Problem, axes: tuple[str, ...]) -> np.ndarray:
    """Residual rows of the signals on `axes`, time-major (rows of one instant together)."""
    sig = [s for s, (_, i) in enumerate(prob.signals) if LINE_AXES[i] in axes]
    return (np.array(sig)[None, :] * prob.n + np.arange(prob.n)[:, None]).ravel()


def _breakaway_estimate(n: str, res, nominal_value: float, floor_h: float) -> Estimate:
    """The profile's value and interval, widened by the model floor (in quadrature, log space);
    refused when the data do not bound it from above or the interval spans > MAX_CI_FACTOR."""
    unit = BY_NAME[n].unit
    lv = math.log(res.value)
    h_lo = math.hypot(lv - math.log(res.lo), floor_h)
    h_hi = math.hypot(math.log(res.hi) - lv, floor_h)
    lo = res.lo if res.lo_at_bound else math.exp(lv - h_lo)  # its sliding friction is a hard lower bound
    hi = math.exp(lv + h_hi)
    if res.hi_at_bound:
        return Estimate(n, unit, nominal_value, identifiable=False,
                        reason=(f"not identifiable from this run (profile): no breakaway it shows bounds it from above "
                                f"(compatible up to {res.hi:.3g} {unit}, the scan's end); held at its nominal value"))
    if hi / lo > MAX_CI_FACTOR ** 2:
        return Estimate(n, unit, nominal_value, identifiable=False,
                        reason=(f"not identifiable from this run (profile): its 95 % interval would span "
                                f"{lo:.3g} .. {hi:.3g} {unit}, wider than a factor {MAX_CI_FACTOR:g} either way; "
                                "held at its nominal value"))
    return Estimate(n, unit, nominal_value, res.value, lo, hi, (math.log(hi) - math.log(lo)) / (2 * Z95))


def _fit(prob: Problem, names: tuple[str, ...], refused: dict[str, str], nom: dict[str, float], pool, max_iter: int,
         start: dict[str, float] | None = None):
    """Screen at the nominal point (or `start`), fit, then drop (and refit without) any parameter whose
    sandwich interval is too wide. Returns (estimates, params, raw, residual, lm info)."""
    thr = math.log(MAX_CI_FACTOR) / Z95
    u_nom = {n: math.log(nom[n]) for n in names}
    evals = 0
    if not names:
        raw = prob.raw(np.zeros(0), ())
        return {}, with_values(prob.base, prob.fixed), raw, prob.profile(raw), {"iterations": 0, "evaluations": 1, "converged": True,
                                                         "message": "no physical parameter to fit"}
    u = np.array([math.log(start[n]) if start and n in start else u_nom[n] for n in names])
    prob.names = names
    step = np.full(len(names), LOG_STEP)
    r = prob(u)
    jac = fd_jacobian(prob, u, r, step, mapper(pool, names, prob.fixed))
    evals += 1 + len(names)
    # screen at the nominal point: directions the run's information cannot reach at all
    noise = max(1.0, float(np.sqrt(np.mean(r ** 2))))
    keep = list(range(len(names)))
    while keep:
        se0 = fisher_se(jac[:, keep]) * noise
        w = int(np.argmax(se0))
        if se0[w] <= 4 * thr:
            break
        refused[names[keep[w]]] = _unident_reason(float(se0[w]), "at the nominal point")
        keep.pop(w)
    iterations = 0
    while True:
        names = tuple(names[k] for k in keep)
        u, jac = u[keep], jac[:, keep]
        prob.names = names
        if not names:
            raw = prob.raw(np.zeros(0), ())
            return {}, with_values(prob.base, prob.fixed), raw, prob.profile(raw), {"iterations": iterations, "evaluations": evals + 1,
                                                             "converged": True, "message": "no identifiable parameter"}
        lo = np.array([u_nom[n] for n in names]) - LOG_BOUND
        hi = lo + 2 * LOG_BOUND
        res = levenberg_marquardt(prob, u, step=np.full(len(names), LOG_STEP), lower=lo, upper=hi,
                                  max_iter=max_iter, mapper=mapper(pool, names, prob.fixed), r0=r, jac0=jac)
        evals += res.evaluations
        iterations += res.iterations
        u, r = res.x, res.residual
        jac = fd_jacobian(prob, u, r, np.full(len(names), LOG_STEP), mapper(pool, names, prob.fixed))  # fresh, for the covariance
        evals += len(names)
        full = np.hstack([jac, prob.offset_jacobian()])
        block_s = _block_s(prob, full.shape[1])
        if block_s is None:
            for n in names:
                refused[n] = (f"the run is too short for an interval: {prob.n / FIT_RATE_HZ:.3g} s gives fewer than "
                              f"{BLOCKS_PER_PARAMETER} blocks of {MIN_BLOCK_S} s per fitted quantity; held at its nominal value")
            keep = []
            prob.names = names
            continue
        cov = _signal_blocked_sandwich(full, r, prob, max(1, int(round(block_s * FIT_RATE_HZ))))
        se = np.sqrt(np.maximum(np.diag(cov)[: len(names)], 0.0) + MODEL_FLOOR_SE_LOG ** 2)
        bad = [k for k in range(len(names)) if not se[k] <= thr]
        if not bad:
            break
        k = max(bad, key=lambda j: se[j])
        refused[names[k]] = _unident_reason(float(se[k]), "after fitting")
        keep = [j for j in range(len(names)) if j != k]
        u = u.copy()
        u[k] = u_nom[names[k]]  # back to nominal; the residual there is what the refit starts from
        prob.names = names
        r = prob(u)
        evals += 1
    est = {}
    for k, n in enumerate(names):
        est[n] = Estimate(n, BY_NAME[n].unit, nom[n], math.exp(u[k]), math.exp(u[k] - Z95 * se[k]),
                          math.exp(u[k] + Z95 * se[k]), float(se[k]))
    raw = prob.raw(u)
    evals += 1
    lm = {"iterations": iterations, "evaluations": evals, "converged": res.converged, "message": res.message,
          "cov": cov}
    return est, with_values(prob.base, {**prob.fixed, **prob.values(u)}), raw, prob.profile(raw), lm


def _block_s(prob: Problem, p: int) -> float | None:
    """Sandwich block length: BLOCK_S, shortened so there are BLOCKS_PER_PARAMETER blocks
    per fitted quantity; None when even MIN_BLOCK_S blocks are too few."""
    duration = prob.n / FIT_RATE_HZ
    b = min(BLOCK_S, duration / (BLOCKS_PER_PARAMETER * p))
    return b if b >= MIN_BLOCK_S else None


def _signal_blocked_sandwich(jac, r, prob: Problem, block: int) -> np.ndarray:
    """Blocks are cut per signal and time window together: rows of all signals in one time
    window form a block (their errors are correlated through the shared physics)."""
    n, ns = prob.n, len(prob.signals)
    order = np.arange(n * ns).reshape(ns, n).T.ravel()  # time-major
    return block_sandwich(jac[order], r[order], block * ns)


def _rms(prob: Problem, r: np.ndarray) -> dict[str, float]:
    rr = r.reshape(len(prob.signals), prob.n)
    return {signal_name(k, i): float(np.sqrt(np.mean(rr[s] ** 2)) * prob.sigma[s])
            for s, (k, i) in enumerate(prob.signals)}


def _unident_reason(se_log: float, when: str) -> str:
    f = math.exp(Z95 * se_log) if np.isfinite(se_log) and se_log < 50 else math.inf
    spread = "unbounded" if not math.isfinite(f) else f"x/{f:.3g} .. x{f:.3g}"
    return (f"not identifiable from this run ({when}): its 95 % interval would span {spread}, "
            f"wider than a factor {MAX_CI_FACTOR:g}; held at its nominal value")


def _offset_estimate(signal: str, value: float, prob: Problem, cov: np.ndarray | None, p: int) -> Estimate:
    s = [signal_name(k, i) for k, i in prob.signals].index(signal)
    if cov is not None:
        se = math.sqrt(max(cov[p + s, p + s], 0.0))  # the offset columns are 1/sigma: parameters in SI
    else:  # nothing physical fitted: the mean's block standard error
        se = float(prob.sigma[s]) / math.sqrt(max(prob.n / (BLOCK_S * FIT_RATE_HZ), 1.0))
    unit = "m" if signal.startswith("slave") else "Pa"
    if unit == "m":
        se = math.hypot(se, _encoder_se(prob, prob.signals[s][1]))
    return Estimate(f"sensor_{signal}_offset_{unit.lower()}", unit, 0.0, value, value - Z95 * se, value + Z95 * se, se, kind="offset")


def _encoder_se(prob: Problem, i: int) -> float:
    """The master encoder's rounding as a slave position (0 for an axis not replayed): the
    replayed master is off by the rounding of each reading less that of the first (uniform
    +-q/2 each, sd q/sqrt(6)), which a held master keeps for a whole hold and a slave offset
    cannot be told from; as slave travel through the area ratio."""
    if i not in prob.lines:
        return 0.0
    sec = prob.base[AXIS_SECTION[LINE_AXES[i]]]
    q = float(prob.base.sensors_encoder_resolution_m)
    return q / math.sqrt(6.0) * sec["human_area_m2"] / sec["slave_area_m2"]


def _imu_bias(run: RunSignals) -> list[Estimate]:
    """IMU mounting offset and angle bias (`twin.imu`), as offsets."""
    from mrlab.twin.imu import fit_imu  # deferred: import cycle twin.fit -> twin -> twin.fit

    return [Estimate(e["name"], "rad", 0.0, e["value"], e["lo"], e["hi"], e["se"], e["identifiable"], e["reason"],
                     kind="offset") for e in fit_imu(run)]


def _derived(fitted: SimParameters, est: dict[str, Estimate], inputs: M.RunInputs) -> list[Estimate]:
    """Line delay and quasi-static dead zone per axis kind, from the fitted parameters,
    with delta-method intervals over the fitted ones (held parameters count as known)."""
    names = [n for n in est]

    def figures(p: SimParameters) -> dict[str, float]:
        geo = line_geometry(p, inputs.tubing_length_m)
        out = {"line_delay_s": geo.delay_s}
        for sec in ("angulation", "insertion"):
            a = p[sec]
            c = geo.compliance_m3_pa + (a["master_air_m3"] + a["slave_air_m3"]) / p["fluid"]["atmosphere_pa"]
            out[f"{sec}_dead_zone_m"] = 2.0 * a["coulomb_n"] * c / a["slave_area_m2"] ** 2
        return out

    f0 = figures(fitted)
    se_log = np.array([est[n].se for n in names]) if names else np.zeros(0)
    grads = {k: np.zeros(len(names)) for k in f0}
    for j, n in enumerate(names):
        h = 1e-4
        value = est[n].value
        assert value is not None  # `est` holds the fitted parameters: each has a value
        fj = figures(with_values(fitted, {n: value * math.exp(h)}))
        for k in f0:
            grads[k][j] = (fj[k] - f0[k]) / h
    out = []
    for k, v in f0.items():
        # independent-parameter delta method (the fitted log covariance's diagonal)
        se = float(np.sqrt(np.sum((grads[k] * se_log) ** 2))) if names else 0.0
        unit = "s" if k.endswith("_s") else "m"
        touched = [n for j, n in enumerate(names) if grads[k][j] != 0.0]
        reason = "" if touched else "from nominal parameters only (none it depends on was identified)"
        out.append(Estimate(k, unit, figures(_nominal_like(fitted, est))[k], v, v - Z95 * se, v + Z95 * se, se,
                            identifiable=bool(touched), reason=reason, kind="derived"))
    return out


def _nominal_like(fitted: SimParameters, est: dict[str, Estimate]) -> SimParameters:
    return with_values(fitted, {n: e.nominal for n, e in est.items() if e.nominal is not None})
