"""Integrity (clock) cases of the accuracy suite: sample clocks of known rate, timestamp
jitter and holes, logged by a rig as a `free` run. Truth: the rate, the interval spread
of ordinary intervals relative to the median (iid timestamp noise of sd s gives interval
sd sqrt(2) s), the longest interval. Gaps belong to max_gap only: one 200 ms hole on a
perfect 1 kHz clock must pass jitter and fail max_gap.

Grid: 100 Hz-2 kHz, jitter 0-8 % of the interval, 0-20 holes of 60-250 ms.
Must-not-pass: a clock with a 200 ms hole (max_gap), a clock with 20 % jitter (jitter),
a 50 Hz stream (sample_rate).
"""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np

from mrlab import topic_names
from mrlab.accuracy.case import Case, Expect, Sample
from mrlab.accuracy.rigcsv import write_csv

TOPIC = topic_names.SLAVE_ACTUATORS
SI = {"slave_q1": "m", "master_q1": "m"}


def _ids(name: str) -> str:
    return f"integrity.{name}@{TOPIC}"


def _case(i: int, rate: float, jitter: float, holes: int, *, quick: bool, name: str | None = None,
          status: dict | None = None, must_not_pass: tuple = ()) -> Case:
    dt = 1 / rate
    gaps = [0.06 + 0.01 * k for k in range(holes)]
    truth = {_ids("sample_rate"): Expect(rate, rel_tol=0.01),
             _ids("jitter"): Expect(jitter, abs_tol=max(0.003, 0.08 * jitter))}
    if holes:
        truth[_ids("max_gap")] = Expect(max(gaps) + dt, abs_tol=4 * jitter * dt + 1e-6)
    region = f"{'<=250' if rate <= 250 else '>250'} Hz, {'holes' if holes else 'no holes'}"
    return Case(kind="free", name=name or f"clock-{i:03d}-{rate:g}hz-j{jitter:g}-h{holes}", region=region,
                params={"rate_hz": rate, "jitter": jitter, "gaps_s": gaps, "dur_s": max(20.0, 3000 / rate)},
                truth=truth, status=status or {}, must_not_pass=must_not_pass, quick=quick, seed=5000 + i)


def _cases() -> list[Case]:
    out = []
    rates, jitters, holes = (100.0, 500.0, 1000.0, 2000.0), (0.0, 0.01, 0.03, 0.08), (0, 1, 20)
    quick = {(1000.0, 0.0, 1), (100.0, 0.03, 20), (2000.0, 0.08, 0), (500.0, 0.01, 1)}
    for i, (r, j, h) in enumerate(itertools.product(rates, jitters, holes)):
        out.append(_case(i, r, j, h, quick=(r, j, h) in quick))
    out.append(_case(90, 1000.0, 0.0, 0, quick=True, name="clock-200ms-hole-perfect-1khz",
                     status={_ids("jitter"): "pass", _ids("max_gap"): "fail"}, must_not_pass=(_ids("max_gap"),)))
    out[-1] = replace(out[-1], params={**out[-1].params, "gaps_s": [0.2]},
                      truth={_ids("jitter"): Expect(0.0, abs_tol=1e-6), _ids("max_gap"): Expect(0.201, abs_tol=1e-6)})
    out.append(_case(91, 1000.0, 0.20, 0, quick=True, name="clock-20pct-jitter", must_not_pass=(_ids("jitter"),),
                     status={_ids("jitter"): "fail"}))
    out.append(_case(92, 50.0, 0.0, 0, quick=True, name="clock-50hz", must_not_pass=(_ids("sample_rate"),),
                     status={_ids("sample_rate"): "fail"}))
    return out


def _times(p: dict, rng: np.random.Generator) -> np.ndarray:
    """Timestamps: a uniform clock + iid noise (interval sd = jitter x dt), holes cut in."""
    dt = 1 / p["rate_hz"]
    n = int(p["dur_s"] * p["rate_hz"])
    t = np.arange(n) * dt + rng.normal(0, p["jitter"] * dt / np.sqrt(2), n)
    t = np.sort(t)
    t = t[np.r_[True, np.diff(t) > 1e-7]]  # a rig's clock never repeats a stamp (ingest refuses it)
    for k, g in enumerate(p["gaps_s"]):
        i = int((k + 1) * t.size / (len(p["gaps_s"]) + 1))
        t[i:] += g  # a hole of g on top of the interval there
    return t - t[0]


def cases() -> list[Case]:
    """The clock grid and the must-not-pass clocks."""
    return _cases()


def generate(case: Case) -> Sample:
    rng = np.random.default_rng(case.seed)
    t = _times(dict(case.params), rng)
    cols = {"slave_q1": 0.01 * np.sin(2 * np.pi * 0.2 * t), "master_q1": 0.01 * np.sin(2 * np.pi * 0.2 * t)}
    # the time column in s or ms (write_csv's choice): 1e-7 s resolution survives both
    return Sample(write_csv(t, cols, rng=rng, si_units=SI), f"{case.name}.csv", {"kind": "free"})
