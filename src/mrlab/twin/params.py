"""The physical parameters a digital twin estimates, and the one adapter between them and
the simulator's parameter set: read a value, write a set of values. Each parameter names
the run signals that excite it, so a run that does not move them is refused for it."""

from __future__ import annotations

from dataclasses import dataclass

from mrlab.sim.params import SimParams

LINE_AXES = ("q1", "q2", "z")  # line i+1 drives axis LINE_AXES[i]
AXIS_SECTION = {"q1": "angulation", "q2": "angulation", "z": "insertion"}


@dataclass(frozen=True)
class PhysicalParameter:
    """A simulator parameter the twin fits: `section.key` in the parameter set, SI `unit`,
    the axes whose motion excites it (any one suffices), and what it stands for."""

    name: str
    section: str
    key: str
    unit: str
    axes: tuple[str, ...]
    what: str

    def get(self, params: SimParams) -> float:
        return float(params[self.section][self.key])


def _section(sec: str, axes: tuple[str, ...]) -> list[PhysicalParameter]:
    return [
        PhysicalParameter(f"{sec}.coulomb_n", sec, "coulomb_n", "N", axes, "sliding friction of the slave seal"),
        PhysicalParameter(f"{sec}.stiction_n", sec, "stiction_n", "N", axes, "breakaway friction of the slave seal"),
        PhysicalParameter(f"{sec}.viscous_n_s_m", sec, "viscous_n_s_m", "N s/m", axes, "viscous seal friction"),
        PhysicalParameter(f"{sec}.slave_air_m3", sec, "slave_air_m3", "m^3", axes,
                          "trapped air at the slave (line compliance; rises with air in a line)"),
    ]


PHYSICAL: tuple[PhysicalParameter, ...] = tuple(
    _section("angulation", ("q1", "q2"))
    + _section("insertion", ("z",))
    + [
        PhysicalParameter("tubing.wall_modulus_pa", "tubing", "wall_modulus_pa", "Pa", LINE_AXES,
                          "effective tube wall modulus (line compliance, wave speed, delay)"),
        PhysicalParameter("tubing.friction_factor", "tubing", "friction_factor", "1", LINE_AXES,
                          "line loss over steady Poiseuille"),
    ]
)
BY_NAME = {p.name: p for p in PHYSICAL}


def with_values(params: SimParams, values: dict[str, float]) -> SimParams:
    """`params` with the named physical parameters set; stiction is kept >= coulomb (the
    simulator refuses otherwise) by raising it to the coulomb value when needed."""
    over: dict[str, dict[str, float]] = {}
    for name, v in values.items():
        p = BY_NAME[name]
        over.setdefault(p.section, {})[p.key] = float(v)
    for sec, t in over.items():
        if "coulomb_n" in t or "stiction_n" in t:
            c = t.get("coulomb_n", params[sec]["coulomb_n"])
            s = t.get("stiction_n", params[sec]["stiction_n"])
            t["stiction_n"] = max(s, c)
    return params.with_overrides(over)


def nominal(params: SimParams, names: tuple[str, ...]) -> dict[str, float]:
    return {n: BY_NAME[n].get(params) for n in names}
