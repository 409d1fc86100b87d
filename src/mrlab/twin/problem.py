"""The twin fit's residual problem: a run's measurements against the forward model's
prediction for a vector of log physical parameters, whitened per signal, with the sensor
offsets profiled out; and the process-pool glue that evaluates it in forked workers."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mrlab.sim.parameters import SimParameters
from mrlab.twin import forward as M
from mrlab.twin.params import LINE_AXES, with_values

FIT_RATE_HZ = 100.0          # residuals are taken at about this rate
MIN_TRAVEL_M = 20e-6         # an axis whose master moved less than this is not excited
NOISE_FLOOR = {"slave": 1e-6, "line": 20.0}


def noise_sigma(x: np.ndarray, floor: float) -> float:
    d = np.diff(x[np.isfinite(x)])
    if d.size < 10:
        return floor
    return max(floor, 1.4826 * float(np.median(np.abs(d - np.median(d)))) / math.sqrt(2.0))


class Problem:
    """Residuals of one run for log physical parameters (offsets profiled out); `names`
    says which parameters a vector holds (the others stay at the base values)."""

    def __init__(self, inputs: M.RunInputs, base: SimParameters) -> None:
        self.inputs, self.base = inputs, base
        stride = max(1, int(round(1.0 / (FIT_RATE_HZ * inputs.dt_s))))
        self.idx = np.arange(stride, inputs.t_s.shape[0], stride)
        self.signals: list[tuple[str, int]] = []  # (slave|line, axis index)
        for i in range(3):
            for kind, arr in (("slave", inputs.slave_m), ("line", inputs.line_pa)):
                if np.all(np.isfinite(arr[self.idx, i])):
                    self.signals.append((kind, i))
        self.lines = tuple(sorted({i for _, i in self.signals if inputs.moved_m[i] >= MIN_TRAVEL_M}))
        self.sigma = np.array([noise_sigma(self._meas(k)[:, i], NOISE_FLOOR[k]) for k, i in self.signals])
        self.meas = np.concatenate([self._meas(k)[self.idx, i] for k, i in self.signals])
        self.n = self.idx.size
        self.names: tuple[str, ...] = ()
        self.fixed: dict[str, float] = {}  # parameters set outside the LM vector (profiled breakaways)

    def _meas(self, kind: str) -> np.ndarray:
        return self.inputs.slave_m if kind == "slave" else self.inputs.line_pa

    def values(self, u: np.ndarray, names: tuple[str, ...] | None = None) -> dict[str, float]:
        return {n: float(math.exp(v)) for n, v in zip(self.names if names is None else names, u)}

    def raw(self, u: np.ndarray, names: tuple[str, ...] | None = None,
            fixed: dict[str, float] | None = None) -> np.ndarray:
        """Weighted (prediction - measurement) before offsets, signal after signal."""
        values = dict(self.fixed if fixed is None else fixed)
        values.update(self.values(u, names))
        pred = M.predict(self.inputs, with_values(self.base, values), self.lines)
        sim = np.concatenate([pred[k][self.idx, i] for k, i in self.signals])
        return (sim - self.meas) * np.repeat(1.0 / self.sigma, self.n)

    def profile(self, raw: np.ndarray) -> np.ndarray:
        """Remove each signal's mean: the least-squares sensor offsets."""
        r = raw.reshape(len(self.signals), self.n)
        return (r - r.mean(axis=1, keepdims=True)).ravel()

    def __call__(self, u: np.ndarray) -> np.ndarray:
        return self.profile(self.raw(u))

    def offsets(self, raw: np.ndarray) -> dict[str, float]:
        r = raw.reshape(len(self.signals), self.n).mean(axis=1) * self.sigma
        return {signal_name(k, i): -float(v) for (k, i), v in zip(self.signals, r)}

    def offset_jacobian(self) -> np.ndarray:
        j = np.zeros((self.n * len(self.signals), len(self.signals)))
        for s in range(len(self.signals)):
            j[s * self.n:(s + 1) * self.n, s] = 1.0 / self.sigma[s]
        return j


def signal_name(kind: str, i: int) -> str:
    return f"slave_{LINE_AXES[i]}" if kind == "slave" else f"line{i + 1}"


_WORKER: dict[str, Any] = {}


def init_worker(problem: Problem) -> None:
    _WORKER["p"] = problem


def eval_worker(task: tuple[tuple[str, ...], np.ndarray, dict[str, float]]) -> np.ndarray:
    names, u, fixed = task
    prob = _WORKER["p"]
    return prob.profile(prob.raw(u, names, fixed))


def mapper(pool, names: tuple[str, ...], fixed: dict[str, float]):
    if pool is None:
        return map

    def m(fun, points):  # the pool's workers evaluate the problem they were forked with
        return pool.map(eval_worker, [(names, u, dict(fixed)) for u in points])
    return m
