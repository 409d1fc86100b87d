"""Protocol inputs the paper does not publish but a reproduction needs, with value,
tolerance, unit and where the value comes from (as the simulator's parameter file states
its parameters): the owner of those protocols' defaults. `mrlab.reproduce.figures` reads
the sources to tell calibration targets from predictions."""

from __future__ import annotations

from dataclasses import dataclass

_C4_OL = ("calibrated (C4 open-loop theta/phi rms: angle_compensation.theta_rms_open 3.81 deg, "
          "angle_compensation.phi_rms_open 2.19 deg; C4's closed-loop figures are held out)")


@dataclass(frozen=True)
class Input:
    """One protocol input: nominal value (SI), tolerance, unit, source."""

    value: float
    tolerance: float
    unit: str
    source: str


# C3's path (docs/simulator.md C3/C4, "The pose x speed calibration"): a least-squares fit in
# log space of the open-loop theta and phi rms (seed means, seeds 0-2, 40 ft) over a pose x
# speed grid, speed bounded by 4 (the top sine at 0.52 Hz, half the 40 ft line's 1 Hz).
ANGLE_COMPENSATION: dict[str, Input] = {
    "pose_q1_m": Input(0.035, 0.005, "m", _C4_OL + ": the pose the path moves about, from mid-stroke (common "
                       "offset; 30-37 mm all give both figures within +-30 % at the fitted speed)"),
    "pose_q2_m": Input(0.035, 0.005, "m", _C4_OL + ": as pose_q1_m (the fit is on the common-mode diagonal)"),
    "path_speed": Input(4.0, 0.5, "1", _C4_OL + ": factor on the path's sine frequencies (0.031-0.13 Hz -> "
                        "0.12-0.52 Hz); the fit sits on its plausibility bound 4 (phi's open-loop rms still "
                        "rises with it), 3.5 still gives both figures in their bands"),
}

INPUTS: dict[str, dict[str, Input]] = {"angle_compensation": ANGLE_COMPENSATION}


def defaults(protocol: str) -> dict[str, float]:
    """The nominal values of a protocol's declared inputs, name -> value."""
    return {k: v.value for k, v in INPUTS.get(protocol, {}).items()}
