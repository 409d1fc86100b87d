"""Monte Carlo draws of the simulator's physical parameters: each parameter with a
tolerance in parameters.toml uniformly within nominal +- tolerance, Latin-hypercube
stratified (n draws cover each range in n equal strata), seeded, reproducible."""

from __future__ import annotations

import numpy as np

from mrlab.sim.parameters import SimParameters, load_parameters, parameter_info


def sampled_names() -> tuple[str, ...]:
    """The parameters a draw varies: those with a tolerance > 0."""
    return tuple(n for n, p in parameter_info().items() if p.tolerance > 0)


def draw(n: int, seed: int = 0, base: SimParameters | None = None) -> list[SimParameters]:
    """`n` parameter sets; stiction is kept >= coulomb friction (the seal's breakaway is
    never below its sliding friction) by raising it where a draw would invert them."""
    if not 1 <= n <= 10_000:
        raise ValueError(f"monte carlo: n must be in 1-10000, got {n}")
    base = base if base is not None else load_parameters()
    info = parameter_info()
    names = sampled_names()
    rng = np.random.default_rng(seed)
    u = (np.argsort(rng.random((len(names), n)), axis=1) + rng.random((len(names), n))) / n  # LHS in [0, 1)
    out = []
    for k in range(n):
        ch = {}
        for j, name in enumerate(names):
            p = info[name]
            ch[name] = getattr(base, name) + p.tolerance * (2.0 * u[j, k] - 1.0)
        for sec in ("angulation", "insertion"):
            ch[f"{sec}_stiction_n"] = max(ch[f"{sec}_stiction_n"], ch[f"{sec}_coulomb_n"])
        out.append(base.replace(**ch))
    return out
