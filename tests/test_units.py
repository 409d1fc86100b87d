"""units.py: every factor agrees with Pint (the reference), and the case of an SI prefix
is read (`mPa` is milli-pascal, `MPa` mega-pascal), also in a CSV column name."""

from __future__ import annotations

import math

import pytest

from mrlab import units
from mrlab.ingest.columns import resolve

pint = pytest.importorskip("pint")
UREG = pint.UnitRegistry()

# mrlab token -> the same unit in Pint's notation (pct is mrlab's own dimensionless token)
PINT_NAME = {"m": "m", "mm": "mm", "cm": "cm", "um": "um", "in": "inch", "ft": "ft", "pa": "Pa", "kpa": "kPa",
             "mpa": "MPa", "bar": "bar", "mbar": "mbar", "psi": "psi", "n": "N", "mn": "mN", "kn": "kN",
             "lbf": "lbf", "rad": "rad", "mrad": "mrad", "deg": "deg", "s": "s", "ms": "ms", "us": "us", "ns": "ns",
             "m_s": "m/s", "mm_s": "mm/s", "hz": "Hz", "1": "dimensionless"}
SI_PINT = {"m": "m", "pa": "Pa", "n": "N", "rad": "rad", "s": "s", "m_s": "m/s", "hz": "Hz", "1": "dimensionless"}


@pytest.mark.parametrize("token", sorted(set(units._UNITS) - {"pct"}))
def test_factor_agrees_with_pint(token):
    si = units.si_of(token)
    expected = UREG.Quantity(1.0, PINT_NAME[token]).to(SI_PINT[si]).magnitude
    assert math.isclose(units.factor(token), expected, rel_tol=1e-12), token


@pytest.mark.parametrize("token, pint_name", [("mPa", "mPa"), ("MPa", "MPa"), ("mN", "mN"), ("MN", "MN")])
def test_prefix_case_is_read(token, pint_name):
    si = "pa" if token.endswith("Pa") else "n"
    assert units.factor(token, si) == pytest.approx(UREG.Quantity(1.0, pint_name).to(SI_PINT[si]).magnitude)


def test_case_insensitive_where_case_means_nothing():
    assert units.factor("PSI") == units.factor("psi") and units.factor("Deg") == units.factor("deg")
    assert units.factor("kPa") == units.factor("KPA") == 1e3
    assert units.factor("mpa") == 1e6 and units.factor("mn") == 1e-3  # the documented lower-case tokens
    assert not units.known("parsec")
    with pytest.raises(ValueError, match="expected 'm'"):
        units.factor("mPa", "m")


def test_a_column_in_millipascal_is_not_read_as_megapascal():
    milli, mega = resolve("line1_mPa"), resolve("line1_MPa")
    assert milli is not None and mega is not None
    assert milli.factor == 1e-3 and mega.factor == 1e6
