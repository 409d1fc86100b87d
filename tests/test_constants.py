"""The robot figures have one owner, `mrlab.constants`; the data files that state them
again (spec versions, simulator parameters, kinematics geometry) must agree with it, and
no source file retypes the literals."""

import re
import tomllib
from pathlib import Path

import pytest

from mrlab import constants as C
from mrlab.kinematics import load_geometry
from mrlab.sim.parameters import parameter_info
from mrlab.units import PSI_PA

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "mrlab"


@pytest.mark.parametrize("spec", sorted((ROOT / "specs").glob("v*.toml")), ids=lambda p: p.name)
def test_spec_constants_agree(spec):
    constants = tomllib.loads(spec.read_text())["constants"]
    assert constants["rail_length_m"] == C.RAIL_LENGTH_M
    assert constants["angulation_piston_area_m2"] == C.ANGULATION_PISTON_AREA_M2
    assert constants["fault_sigma_pa"] == pytest.approx(C.FAULT_SIGMA_PA, abs=0.05)  # written to 0.1 Pa


def test_simulator_parameters_agree():
    p = {k: v.value for k, v in parameter_info().items()}
    assert p["angulation_stroke_m"] == C.RAIL_LENGTH_M
    assert p["angulation_slave_area_m2"] == C.ANGULATION_PISTON_AREA_M2
    assert p["insertion_stroke_m"] == C.NEEDLE_CYLINDER_M
    assert p["insertion_slave_area_m2"] == C.NEEDLE_PISTON_AREA_M2


def test_kinematics_geometry_agrees():
    g = load_geometry()
    assert g.rail_length_m == C.RAIL_LENGTH_M
    assert g.needle_cylinder_m == C.NEEDLE_CYLINDER_M


def test_derived_values():
    assert C.FAULT_SIGMA_PA == 3.0 * PSI_PA
    # G3 publishes both, rounded: pi r^2 = 4.08 cm^2 against 4.1 cm^2
    assert abs(3.141592653589793 * C.ANGULATION_PISTON_RADIUS_M**2 - C.ANGULATION_PISTON_AREA_M2) < 0.05e-4


# literal spellings of owned values that must not come back in src (the owner excepted)
RETYPED = {
    "psi in Pa": r"6894\.757",
    "ft in m": r"(?<![\d.])0\.3048(?!\d)",
    "G3 piston area": r"(?<![\d.])4\.1e-0?4(?!\d)",
    "C2 sigma": r"(?<![\d.])3(\.0)? \* PSI_PA",
}


def test_owned_literals_not_retyped():
    owners = {SRC / "constants.py", SRC / "units.py"}
    found = []
    for path in sorted(SRC.rglob("*.py")):
        if path in owners:
            continue
        for lineno, line in enumerate(path.read_text().splitlines(), 1):
            code = line.split("#", 1)[0]
            for what, pattern in RETYPED.items():
                if re.search(pattern, code):
                    found.append(f"{path.relative_to(SRC)}:{lineno}: {what}: {line.strip()}")
    assert not found, "import it from mrlab.constants / mrlab.units:\n" + "\n".join(found)
