"""Unit conversion at the edges: rigs and people speak mm, psi, deg, ft; mrlab keeps SI.

`to_si(values, unit)` returns values in the SI unit of the same dimension. The SI unit
of each schema field is its name suffix (`q1_m`, `line1_pa`, `force_n`, `theta_rad`).

Tokens are read case-insensitively (`PSI`, `Deg`, `line1_KPA`), except where the case
of an SI prefix changes the meaning: `mPa` is milli-pascal and `MPa` mega-pascal, `mN`
milli- and `MN` mega-newton (`_CASED`, matched exactly first). A lower-case token keeps
its one documented meaning (`mpa` = MPa, `mn` = mN). The factors are checked against
Pint in the tests (docs/dependencies.md says why the table stays here).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # numpy is imported where arrays are converted: `mrlab --help` and the catalog reads need none
    import numpy as np
    from numpy.typing import ArrayLike, NDArray

# unit token (lower-case) -> (SI unit token, factor to SI, offset)
_UNITS: dict[str, tuple[str, float]] = {
    # length
    "m": ("m", 1.0),
    "mm": ("m", 1e-3),
    "cm": ("m", 1e-2),
    "um": ("m", 1e-6),
    "in": ("m", 0.0254),
    "ft": ("m", 0.3048),
    # pressure
    "pa": ("pa", 1.0),
    "kpa": ("pa", 1e3),
    "mpa": ("pa", 1e6),
    "bar": ("pa", 1e5),
    "mbar": ("pa", 1e2),
    "psi": ("pa", 6894.757293168361),
    # force
    "n": ("n", 1.0),
    "mn": ("n", 1e-3),
    "kn": ("n", 1e3),
    "lbf": ("n", 4.4482216152605),
    # angle
    "rad": ("rad", 1.0),
    "mrad": ("rad", 1e-3),
    "deg": ("rad", math.pi / 180.0),
    # time
    "s": ("s", 1.0),
    "ms": ("s", 1e-3),
    "us": ("s", 1e-6),
    "ns": ("s", 1e-9),
    # velocity
    "m_s": ("m_s", 1.0),
    "mm_s": ("m_s", 1e-3),
    # frequency
    "hz": ("hz", 1.0),
    # dimensionless
    "1": ("1", 1.0),
    "pct": ("pct", 1.0),
}

# spellings whose case carries an SI prefix (milli vs mega): matched exactly, before `_UNITS`
_CASED: dict[str, tuple[str, float]] = {
    "mPa": ("pa", 1e-3),
    "MPa": ("pa", 1e6),
    "mN": ("n", 1e-3),
    "MN": ("n", 1e6),
}

# The SI unit set, owned here: the spec loader accepts these units and the schema registry
# reads them as field-name suffixes ("1" is dimensionless, written without a suffix).
SI_UNITS: frozenset[str] = frozenset(si for si, _ in _UNITS.values())


def _lookup(unit: str) -> tuple[str, float] | None:
    """(SI token, factor) of `unit`: its exact spelling if the case carries a prefix, else
    the case-insensitive token; None if unknown."""
    if unit in _CASED:
        return _CASED[unit]
    return _UNITS.get(unit.lower())


def known(unit: str) -> bool:
    """True if `unit` is a unit token mrlab converts (see the module docstring for case)."""
    return _lookup(unit) is not None


def si_of(unit: str) -> str:
    """The SI unit token of `unit`'s dimension (e.g. 'psi' -> 'pa')."""
    hit = _lookup(unit)
    if hit is None:
        raise ValueError(f"unknown unit {unit!r}; known: {sorted(_UNITS)}")
    return hit[0]


def factor(unit: str, si_unit: str | None = None) -> float:
    """Multiplier from `unit` to SI; checks the dimension when `si_unit` is given."""
    hit = _lookup(unit)
    if hit is None:
        raise ValueError(f"unknown unit {unit!r}; known: {sorted(_UNITS)}")
    si, f = hit
    if si_unit is not None and si != si_unit.lower():
        raise ValueError(f"unit {unit!r} is a {si!r} quantity, expected {si_unit!r}")
    return f


def to_si(values: ArrayLike, unit: str, si_unit: str | None = None) -> NDArray[np.float64]:
    """`values` in `unit` converted to SI (float64)."""
    import numpy as np  # deferred: start-up time (issue 19), loads numpy only when used

    f = factor(unit, si_unit)
    arr = np.asarray(values, dtype=np.float64)
    return arr if f == 1.0 else arr * f


def from_si(values: np.ndarray, unit: str) -> np.ndarray:
    """SI `values` converted to `unit` (for display and CSV export)."""
    import numpy as np  # deferred: start-up time (issue 19), loads numpy only when used

    return np.asarray(values, dtype=np.float64) / factor(unit)


PSI_PA = _UNITS["psi"][1]
FT_M = _UNITS["ft"][1]
MM_M = 1e-3
DEG_RAD = math.pi / 180.0
