"""Numerical convergence: every figure the validators compute from a simulated run at the
default resolution (integration_line_segments, integration_substep_s in parameters.toml)
changes by less than 2 % when the line segments are doubled or the time step halved, at
every line length the protocols use (15, 30, 40, 45 ft).

A figure that is a fraction near zero (a loss of 3 %, a reduction of -2 %) is compared
absolutely, within 0.005; a latency or delay within half a 1 kHz sample (0.5 ms). C1's
four reductions are the exception, stated: the puncture falls at some phase of the 20 Hz
assist, so they move under any small perturbation (time step, segments, seed) without a
trend (45 ft, dt 1e-4 -> 5e-5 -> 2.5e-5 -> 1.25e-5: mean force reduction 0.247, 0.235,
0.245, 0.242; the peak reduction at 40 ft 0.116 -> 0.084 with 64 segments); they are held
to 0.05 absolute, their spread. The unassisted peak (1.97 N) converges to 0.05 %.

The default run holds the bounded form (the worst line, 45 ft, on two short protocols);
`-m slow` runs every protocol at every length.
"""

from __future__ import annotations

import math

import pytest

from mrlab.protocols import get_protocol
from mrlab.sim import load_parameters, simulate
from mrlab.validate import load_spec, validate_run

FT = 0.3048
LENGTHS_FT = (15, 30, 40, 45)
REL = 0.02
ABS_FRACTION = 0.005
C1_SENSITIVE = ("penetration.peak_force_reduction", "penetration.mean_force_reduction",
                "penetration.mean_pressure_reduction", "penetration.deflection_reduction")  # fmt: skip
C1_ABS = 0.05
TIME_ABS_S = 5e-4
SKIP = ("integrity.", "limits.")  # sample bookkeeping and extremes, not physics figures
PROTOCOLS = ("staircase", "trapezoid", "chirp", "insertion_steps", "insertion_force", "penetration",
             "virtual_fixture", "angle_compensation")  # fmt: skip


def figures(name: str, length_ft: float, params) -> dict[str, float]:
    """check_id -> value of every verdict with a finite value (C1 against its baseline)."""
    spec = load_spec()
    base = None
    if name == "penetration":
        base = simulate("penetration_baseline", tubing_length_m=length_ft * FT, seed=1, params=params)
    run = simulate(get_protocol(name), tubing_length_m=length_ft * FT, seed=1, params=params)
    out = {}
    for v in validate_run(run, spec, baseline=base).verdicts:
        d = v.to_dict()
        if d["value"] is not None and math.isfinite(d["value"]) and not d["check_id"].startswith(SKIP):
            out[d["check_id"]] = float(d["value"])
    if name == "penetration_baseline":
        out["penetration.unassisted_peak_n"] = float(run.signal("needle_force")[1].max())
    return out


def unconverged(a: dict[str, float], b: dict[str, float]) -> list[str]:
    """Figures of `a` that `b` (a refinement) moves beyond the bounds above."""
    bad = []
    for k, va in a.items():
        if k not in b:
            bad.append(f"{k}: missing after refinement")
            continue
        d = abs(b[k] - va)
        leaf = k.split(".")[-1]
        if k in C1_SENSITIVE:
            ok = d <= C1_ABS
        elif leaf.endswith(("latency", "lag", "delay")):
            ok = d <= REL * abs(va) or d <= TIME_ABS_S
        elif abs(va) < 1.0 and leaf.endswith(("loss", "reduction", "_ratio")):
            ok = d <= REL * abs(va) or d <= ABS_FRACTION
        else:
            ok = d <= REL * abs(va)
        if not ok:
            bad.append(f"{k}: {va:.6g} -> {b[k]:.6g} ({d / max(abs(va), 1e-300) * 100:.1f} %)")
    return bad


def refinements():
    p = load_parameters()
    return p, (p.replace(integration_line_segments=2 * p.integration_line_segments),
               p.replace(integration_substep_s=p.integration_substep_s / 2))


def test_default_resolution_is_converged_on_the_longest_line():
    """45 ft (most segments per wavelength needed): the trapezoid (A5, kinematics) and the
    unassisted C1 penetration at default, doubled segments and halved step."""
    p, refined = refinements()
    for name in ("trapezoid", "penetration_baseline"):
        a = figures(name, 45, p)
        assert len(a) >= 3, a
        for q in refined:
            assert not unconverged(a, figures(name, 45, q)), (name, unconverged(a, figures(name, 45, q)))


def test_the_former_default_was_not_converged():
    """8 segments (the former default) cut the 45 ft line off near 20 Hz: the assist no
    longer reaches the needle and C1's reductions collapse (0.25 -> 0.00)."""
    p = load_parameters()
    coarse = figures("penetration", 45, p.replace(integration_line_segments=8))
    fine = figures("penetration", 45, p)
    assert fine["penetration.mean_force_reduction"] > 0.15 > coarse["penetration.mean_force_reduction"]


@pytest.mark.slow
@pytest.mark.parametrize("length_ft", LENGTHS_FT)
@pytest.mark.parametrize("name", PROTOCOLS)
def test_every_figure_converges(name, length_ft):
    p, refined = refinements()
    a = figures(name, length_ft, p)
    for q in refined:
        bad = unconverged(a, figures(name, length_ft, q))
        assert not bad, bad
