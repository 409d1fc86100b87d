"""The physical parameters a digital twin estimates, and the one adapter between them and
the simulator's parameter set: read a value, write a set of values. Each parameter names
the run signals that excite it, so a run that does not move them is refused for it."""

from __future__ import annotations

from dataclasses import dataclass

from mrlab.sim.parameters import SimParameters, parameter_info

LINE_AXES = ("q1", "q2", "z")  # line i+1 drives axis LINE_AXES[i]
AXIS_SECTION = {"q1": "angulation", "q2": "angulation", "z": "insertion"}


@dataclass(frozen=True)
class PhysicalParameter:
    """A simulator parameter the twin fits: its `name` in `SimParameters` (unit, tolerance
    and source in parameters.toml), the axes whose motion excites it (any one suffices),
    and what it stands for on a rig."""

    name: str
    axes: tuple[str, ...]
    what: str

    @property
    def unit(self) -> str:
        return parameter_info()[self.name].unit

    def get(self, params: SimParameters) -> float:
        return float(getattr(params, self.name))


def _section(sec: str, axes: tuple[str, ...]) -> list[PhysicalParameter]:
    return [
        PhysicalParameter(f"{sec}_coulomb_n", axes, "sliding friction of the slave seal"),
        PhysicalParameter(f"{sec}_stiction_n", axes, "breakaway friction of the slave seal"),
        PhysicalParameter(f"{sec}_viscous_n_s_m", axes, "viscous seal friction"),
        PhysicalParameter(f"{sec}_slave_air_m3", axes, "trapped air at the slave (compliance; rises with air in a line)"),
    ]


PHYSICAL: tuple[PhysicalParameter, ...] = tuple(
    _section("angulation", ("q1", "q2"))
    + _section("insertion", ("z",))
    + [
        PhysicalParameter("tubing_wall_modulus_pa", LINE_AXES, "effective tube wall modulus (line compliance, delay)"),
        PhysicalParameter("tubing_friction_factor", LINE_AXES, "line loss over steady Poiseuille"),
    ]
)
BY_NAME = {p.name: p for p in PHYSICAL}
# Breakaway forces fitted by a profile scan (`twin.profile`), each bounded below by its
# section's sliding friction: the data depend on them through discrete slip events, and
# on the insertion axis the operator's compliant hand pushes only as hard as the breakaway
# takes (a cliff in the residual just above the truth). The angulation breakaway stays in
# the gradient fit: its drive is the stiff joystick, and the profile, which holds the
# other parameters, lands 11 % off on a staircase where the joint fit covers the truth.
BREAKAWAY = {"insertion_stiction_n": "insertion_coulomb_n"}


def with_values(params: SimParameters, values: dict[str, float]) -> SimParameters:
    """`params` with the named physical parameters set; stiction is kept >= coulomb (the
    simulator refuses otherwise) by raising it to the coulomb value when needed."""
    changes = {n: float(v) for n, v in values.items() if n in BY_NAME}
    unknown = set(values) - set(changes)
    if unknown:
        raise ValueError(f"twin: unknown parameters {sorted(unknown)}; known: {', '.join(BY_NAME)}")
    for sec in AXIS_SECTION.values():
        c, s = f"{sec}_coulomb_n", f"{sec}_stiction_n"
        if c in changes or s in changes:
            cv = changes.get(c, getattr(params, c))
            changes[s] = max(changes.get(s, getattr(params, s)), cv)
    return params.replace(**changes)


def nominal(params: SimParameters, names: tuple[str, ...]) -> dict[str, float]:
    return {n: BY_NAME[n].get(params) for n in names}
