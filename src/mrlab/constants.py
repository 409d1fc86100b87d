"""The robot's published geometry and hydraulics figures and the acquisition default, owned
here (SI units; IDs refer to SPECS.md). Code imports them; the data files that state them
again (specs/v*.toml, sim/parameters.toml, kinematics/geometry.toml) are checked against
them by tests/test_constants.py."""

from __future__ import annotations

from mrlab.units import PSI_PA

RAIL_LENGTH_M = 0.108
"""G2: angulation cylinder rail length L_s (10.8 cm); strokes are +- L_s / 2 from mid-stroke."""

ANGULATION_PISTON_RADIUS_M = 0.0114
"""G3: angulation piston radius (1.14 cm)."""

ANGULATION_PISTON_AREA_M2 = 4.1e-4
"""G3: angulation piston area A_s (4.1 cm^2, as published; pi r^2 of the radius is 4.08)."""

NEEDLE_CYLINDER_M = 0.116
"""G5: needle (insertion) cylinder length L_n (11.6 cm)."""

NEEDLE_PISTON_AREA_M2 = 6.75e-5
"""G6: needle piston area A_0 (0.675 cm^2)."""

FAULT_SIGMA_PSI = 3.0
"""C2: the virtual fixture's fault level sigma, in psi as published."""

FAULT_SIGMA_PA = FAULT_SIGMA_PSI * PSI_PA
"""C2: the fault level sigma = 3 psi in Pa (|P| > sigma on a line raises the fault)."""

DEFAULT_RATE_HZ = 1000.0
"""Default sample rate of simulated and live runs (the rigs log at 1 kHz)."""
