"""Accuracy of the twin fit, measured: simulator runs with known parameters over a grid
of protocols, line lengths, true parameter values and seeds, fitted back; the coverage
of the 95 % intervals and the errors per parameter. `python -m mrlab.twin.coverage
--out docs/accuracy-twin.md` writes the table (tests run a bounded form)."""

from __future__ import annotations

import argparse
import itertools
import time
from dataclasses import dataclass, field

import numpy as np

from mrlab.protocols import get_protocol
from mrlab.sim import load_parameters, simulate
from mrlab.sim.robot import Robot
from mrlab.twin.fit import FitResult, fit_run
from mrlab.twin.imu import NAMES as IMU_NAMES
from mrlab.twin.imu import fit_imu
from mrlab.twin.params import with_values
from mrlab.units import FT_M

# short forms of the protocols, so a grid case costs seconds
SHORT = {
    "staircase": dict(n_steps=10, step_m=0.002, period_s=2.0),
    "chirp": dict(sweeps=1, sweep_s=40.0),
    "insertion_steps": dict(chirp_s=20.0),
}
TRUTHS = {
    "nominal": {},
    "low_friction_more_air": {"angulation_coulomb_n": 5.2, "angulation_stiction_n": 6.6, "angulation_slave_air_m3": 1.8e-6,
                              "insertion_coulomb_n": 0.045, "insertion_slave_air_m3": 0.14e-6},
    "high_friction_less_air": {"angulation_coulomb_n": 7.5, "angulation_stiction_n": 8.8, "angulation_slave_air_m3": 0.8e-6,
                               "angulation_viscous_n_s_m": 520.0, "tubing_wall_modulus_pa": 2.4e7},
    # the insertion seal worn sticky, the line stiffer (less air, stiffer wall)
    "sticky_insertion_stiff_line": {"insertion_coulomb_n": 0.08, "insertion_stiction_n": 0.11,
                                    "insertion_slave_air_m3": 0.07e-6, "tubing_wall_modulus_pa": 3.6e7,
                                    "tubing_friction_factor": 3.0},
}


@dataclass
class Case:
    protocol: str
    length_ft: float
    truth: str
    seed: int
    ripple: bool = True  # the truth's friction varies along the stroke (the twin fits its average)
    hand: bool = True    # the operator's hand holds the insertion handle (as on every bench run)

    @property
    def label(self) -> str:
        return (f"{self.protocol} {self.length_ft:g} ft {self.truth} seed {self.seed}{'' if self.ripple else ' no-ripple'}"
                f"{'' if self.hand else ' hand-off'}")


def run_case(case: Case, workers: int = 1) -> tuple[dict[str, float], FitResult, float]:
    """(true values, fit, seconds) of one case."""
    base = load_parameters()
    # The simulated bench's operator holds the insertion handle with the hand model of
    # parameters.toml [operator] (a compliant grip with friction that pushes only as hard as
    # the slave's breakaway takes: docs/simulator.md, "The twin and the operator's hand");
    # `hand=False` makes the master a position source, as the twin replays it.
    truth = with_values(base, TRUTHS[case.truth])
    if not case.hand:
        truth = truth.replace(operator_hand_mass_kg=0.0)
    if not case.ripple:
        truth = truth.replace(angulation_ripple=0.0, insertion_ripple=0.0)
    proto = get_protocol(case.protocol)
    if case.protocol in SHORT:
        proto = proto.with_params(**SHORT[case.protocol])
    run = simulate(proto, tubing_length_m=case.length_ft * FT_M, seed=case.seed, params=truth)
    t0 = time.perf_counter()
    fit = fit_run(run, params=base, workers=workers)
    true = {e.name: float(getattr(truth, e.name)) for e in fit.estimates if e.kind == "physical"}

    bias = Robot(truth, tubing_length_m=case.length_ft * FT_M, seed=case.seed).sensors.imu_bias_rad
    true["sensor_imu_theta_bias_rad"], true["sensor_imu_phi_bias_rad"] = bias
    true["sensors_imu_mount_x_rad"] = truth.sensors_imu_mount_x_rad
    true["sensors_imu_mount_y_rad"] = truth.sensors_imu_mount_y_rad
    for e in fit.estimates:
        if e.kind == "offset" and e.name not in true:
            true[e.name] = 0.0  # the simulator's pressure and position sensors carry no offset
    return true, fit, time.perf_counter() - t0


def grid(protocols=("staircase", "chirp", "insertion_steps"), lengths_ft=(15.0, 30.0, 45.0),
         truths=tuple(TRUTHS), seeds=(1,), ripple=(True, False)) -> list[Case]:
    """Every combination; each (length, truth) pair gets its own seeds (seed + 100 k), so
    the noise differs between them and a coverage count is not one draw counted again."""
    pairs = list(itertools.product(lengths_ft, truths))
    return [Case(p, L, t, s + 100 * pairs.index((L, t)), r)
            for p, (L, t), s, r in itertools.product(protocols, pairs, seeds, ripple)]


@dataclass
class ImuScore:
    """The IMU offsets' tally over a calibration grid: cases, refusals, covered by the 95 %
    interval per offset, the mean squared standardised error (1 when the intervals are
    honest) and the cases where all four missed together (one shared error direction)."""

    n: int = 0
    refused: int = 0
    covered: dict[str, int] = field(default_factory=lambda: dict.fromkeys(IMU_NAMES, 0))
    z2: dict[str, float] = field(default_factory=lambda: dict.fromkeys(IMU_NAMES, 0.0))
    all_missed: int = 0
    reasons: list[str] = field(default_factory=list)


def imu_calibration(protocols=("staircase", "chirp"), lengths_ft=(15.0, 30.0, 45.0), truths=tuple(TRUTHS),
                    seeds: int = 8, seed0: int = 30000) -> ImuScore:
    """Coverage of `twin.imu`'s intervals on model-correct simulator runs (no ripple) with
    known offsets: simulation plus the IMU fit only (no full twin fit), so a grid of a few
    hundred runs costs about a minute. Seeds seed0 + 1000 k + s (k: the (length, truth) pair), distinct from `grid`'s."""
    base = load_parameters()
    sc = ImuScore()
    for protocol in protocols:
        proto = get_protocol(protocol).with_params(**SHORT[protocol])
        for k, (length, tr) in enumerate(itertools.product(lengths_ft, truths)):
            truth = with_values(base, TRUTHS[tr]).replace(angulation_ripple=0.0, insertion_ripple=0.0)
            for s in range(seeds):
                seed = seed0 + 1000 * k + s
                run = simulate(proto, tubing_length_m=length * FT_M, seed=seed, params=truth)
                bias = Robot(truth, tubing_length_m=length * FT_M, seed=seed).sensors.imu_bias_rad
                true = dict(zip(IMU_NAMES, (truth.sensors_imu_mount_x_rad, truth.sensors_imu_mount_y_rad, *bias)))
                est = fit_imu(run)
                sc.n += 1
                if not all(e["identifiable"] for e in est):
                    sc.refused += 1
                    sc.reasons.append(f"{protocol} {length:g} ft {tr} seed {seed}: {est[0]['reason']}")
                    continue
                hit = [e["lo"] <= true[e["name"]] <= e["hi"] for e in est]
                for e, h in zip(est, hit):
                    sc.covered[e["name"]] += int(h)
                    sc.z2[e["name"]] += ((e["value"] - true[e["name"]]) / e["se"]) ** 2
                sc.all_missed += int(not any(hit))
    return sc


def imu_markdown(sc: ImuScore) -> list[str]:
    """The IMU calibration grid's section of the accuracy page."""
    from scipy.stats import binom, chi2  # deferred: only the accuracy page needs the reference bands

    m = sc.n - sc.refused
    lo_c, hi_c = int(binom.ppf(0.025, m, 0.95)), int(binom.isf(0.025, m, 0.95))
    lo_z, hi_z = chi2.ppf(0.025, max(m, 1)) / max(m, 1), chi2.isf(0.025, max(m, 1)) / max(m, 1)
    lines = ["## IMU offsets on a calibration grid (`imu_calibration`)", "",
             f"{sc.n} model-correct runs (staircase and chirp short forms x line lengths x `TRUTHS` x seeds, no",
             "ripple), IMU fit only (no twin fit, so many seeds are cheap). The table above has one seed per (protocol,",
             "length, truth), and in a chirp the four estimates share one weakly identified direction (mount against",
             "bias): one unlucky seed is a miss of all four, so its IMU rows are a few draws counted four times. Here",
             f"the intervals are measured on {m} identified runs ({sc.refused} refused): honest 95 % intervals cover",
             f"{lo_c}-{hi_c} of them 95 % of the time (binomial), and their mean squared standardised error lies in",
             f"{lo_z:.2f}-{hi_z:.2f} (chi-square). Runs where all four missed together: {sc.all_missed}.", "",
             "| offset | identified | coverage of 95 % CI | mean squared standardised error (1 if honest) |", "|---|---|---|---|"]
    for name in IMU_NAMES:
        c = sc.covered[name]
        lines.append(f"| `{name}` | {m} | {c}/{m} ({100 * c / max(m, 1):.1f} %) | {sc.z2[name] / max(m, 1):.2f} |")
    return lines


@dataclass
class Score:
    """One parameter's tally over the grid cases of one ripple setting."""

    n: int = 0
    identified: int = 0
    covered: int = 0
    rel_err: list[float] = field(default_factory=list)
    abs_err: list[float] = field(default_factory=list)
    refused: list[str] = field(default_factory=list)


def score(cases: list[Case], workers: int = 1) -> tuple[dict[tuple[str, bool], Score], list[float]]:
    """Per (parameter, ripple): cases identified, covered by the 95 % interval, median
    |relative error|; plus the refusals and the fit times."""
    rows: dict[tuple[str, bool], Score] = {}
    times = []
    for c in cases:
        true, fit, dt = run_case(c, workers)
        times.append(dt)
        for e in fit.estimates:
            if e.kind == "derived" or e.name not in true:
                continue
            key = (e.name, c.ripple)
            r = rows.setdefault(key, Score())
            r.n += 1
            if not e.identifiable or e.value is None:
                r.refused.append(f"{c.label}: {e.reason}")
                continue
            assert e.lo is not None and e.hi is not None  # an identified estimate carries its interval
            r.identified += 1
            t = true[e.name]
            r.covered += int(e.lo <= t <= e.hi)
            r.abs_err.append(abs(e.value - t))
            if t != 0:
                r.rel_err.append(abs(e.value / t - 1))
    return rows, times


def markdown(rows: dict[tuple[str, bool], Score], times: list[float], cases: list[Case], imu: ImuScore) -> str:
    lines = [
        "# Accuracy of the digital twin fit (`mrlab fit`)",
        "",
        "Generated by `python -m mrlab.twin.coverage --out docs/accuracy-twin.md`: simulator runs with known",
        "parameters, fitted back by `mrlab.twin.fit_run`; a 95 % interval *covers* when it holds the true value.",
        f"Grid: {len(cases)} cases = protocols {sorted({c.protocol for c in cases})} (short forms, "
        "`mrlab.twin.coverage.SHORT`) x line lengths "
        f"{sorted({c.length_ft for c in cases})} ft x true parameter sets {sorted({c.truth for c in cases})} "
        "(`TRUTHS`) x seeds, with and without the friction ripple along the stroke (the twin models the "
        "stroke-average friction, so with ripple the data carry model error the intervals must absorb). Every",
        "simulated bench has the operator's hand on the insertion handle (`[operator]` in parameters.toml), as a",
        "real run has; the twin replays the recorded master positions.",
        f"Fit time per case: median {np.median(times):.1f} s, max {np.max(times):.1f} s (one process, shared machine).",
        "",
        "| parameter | truth ripple | cases | identified | coverage of 95 % CI | median abs rel. error | median abs error |",
        "|---|---|---|---|---|---|---|",
    ]
    for (name, rip), r in sorted(rows.items()):
        cov = f"{r.covered}/{r.identified} ({100 * r.covered / r.identified:.0f} %)" if r.identified else "-"
        rel = f"{100 * np.median(r.rel_err):.2g} %" if r.rel_err else "-"
        ab = f"{np.median(r.abs_err):.3g}" if r.abs_err else "-"
        lines.append(f"| `{name}` | {'yes' if rip else 'no'} | {r.n} | {r.identified} | {cov} | {rel} | {ab} |")
    lines += [
        "",
        "How to read it: *no ripple* rows are the model-correct case (the data come from the model the twin",
        "fits, plus sensor noise): coverage there tests the intervals themselves. *ripple* rows carry the model",
        "error a bench always has (here: the friction's variation along the stroke, which the twin averages);",
        "their coverage is what to expect on a rig, and it is lowest for the breakaway (stiction) forces and for",
        "the offsets of the driven line, which absorb part of that error. Intervals are 95 % from a block",
        "sandwich (2 s blocks, raised to at least the model-based variance) with a floor of +-2 % on physical",
        "parameters (`mrlab.twin.fit.MODEL_FLOOR_SE_LOG`). A parameter whose interval would span more than a",
        "factor 2 is refused (\"not identifiable\"), as is one whose axis the run does not move (\"not excited\").",
        "`insertion_stiction_n` is fitted by a profile scan (`mrlab.twin.profile`: likelihood-ratio interval with",
        "a blocked dispersion, same floor), not by the gradient fit: with the hand its residual has a cliff just",
        "above the truth (docs/simulator.md, \"The twin and the operator's hand\").",
        "",
    ]
    lines += imu_markdown(imu)
    lines += ["", "## Refusals (reported unidentifiable, no number)", ""]
    for (name, rip), r in sorted(rows.items()):
        for why in r.refused[:3]:
            lines.append(f"- `{name}` ({'ripple' if rip else 'no ripple'}): {why}")
        if len(r.refused) > 3:
            lines.append(f"- `{name}` ({'ripple' if rip else 'no ripple'}): ... {len(r.refused) - 3} more")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default=None)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--quick", action="store_true", help="one length, one truth")
    a = ap.parse_args(argv)
    cases = grid(lengths_ft=(30.0,), truths=("low_friction_more_air",)) if a.quick else grid()
    rows, times = score(cases, a.workers)
    imu = imu_calibration(lengths_ft=(30.0,), truths=("low_friction_more_air",)) if a.quick else imu_calibration()
    text = markdown(rows, times, cases, imu)
    if a.out:
        with open(a.out, "w") as fh:
            fh.write(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
