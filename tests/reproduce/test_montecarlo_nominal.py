"""Monte Carlo draws about the nominal parameters agree with the deterministic figures:
wherever the nominal run puts a figure inside its agreement band at its published line
length, the median over draws within the tolerances of parameters.toml lands there too
(the tolerances are set so: docs/simulator.md, "Monte Carlo tolerances"). Before, three
draws put N2's median at 3.23 Hz (nominal 2.75) and one draw A6 at 1.44 Hz.

Default: N1, N2, N4 on 3 draws (insertion_steps, 15 ft, ~6 s); `-m slow`: every protocol
with a calibration target at its published length, 10 draws.
"""

from __future__ import annotations

import pytest

from mrlab.reproduce.figures import load_figures
from mrlab.reproduce.montecarlo import run_tasks, tasks
from mrlab.reproduce.report import summarise
from mrlab.reproduce.sampling import draw
from mrlab.sim import load_parameters
from mrlab.validate import load_spec


def disagreements(cases: tuple[tuple[str, float], ...], n: int, workers: int) -> tuple[list[str], int]:
    """Figures inside their band at nominal whose median over `n` draws is not; and how
    many figures were compared."""
    figs = [f for f in load_figures(load_spec()) if f.lo is not None and f.hi is not None]
    bad, compared = [], 0
    for proto, length in cases:
        nominal = summarise(run_tasks(tasks([proto], [length], [load_parameters()], seed=1), workers=1), figs)
        drawn = summarise(run_tasks(tasks([proto], [length], draw(n, seed=11), seed=1), workers=workers), figs)
        for f in figs:
            if length not in f.lengths_ft or f.check_id not in nominal:
                continue
            nom = nominal[f.check_id][length].median
            if not f.lo <= nom <= f.hi:  # a nominal miss (e.g. C4) is reported, not tested here
                continue
            compared += 1
            d = drawn[f.check_id][length]
            if not (d.n >= n - 1 and f.lo <= d.median <= f.hi):
                bad.append(f"{f.check_id} at {length:g} ft: nominal {nom:.4g}, median {d.median:.4g} "
                           f"[{d.p5:.4g}, {d.p95:.4g}] (n {d.n}) vs band [{f.lo:.4g}, {f.hi:.4g}]")
    return bad, compared


def test_insertion_motion_draws_agree_with_nominal():
    bad, compared = disagreements((("insertion_steps", 15.0),), n=3, workers=1)
    assert compared >= 3  # N1, N2, N4
    assert not bad, bad


@pytest.mark.slow
def test_every_calibrated_protocol_draws_agree_with_nominal():
    cases = (("insertion_steps", 15.0), ("insertion_force", 15.0), ("penetration", 15.0),
             ("staircase", 40.0), ("chirp", 40.0), ("trapezoid", 40.0), ("virtual_fixture", 40.0))
    bad, compared = disagreements(cases, n=10, workers=2)
    assert compared >= 15
    assert not bad, bad
