"""Protocol inputs the paper does not publish but a reproduction needs, with value,
tolerance, unit and where the value comes from (as the simulator's parameter file states
its parameters): the owner of those protocols' defaults. `mrlab.reproduce.figures` reads
the sources to tell calibration targets from predictions."""

from __future__ import annotations

from dataclasses import dataclass

_C4 = ("calibrated (C4: the four rms of the error table, theta open/closed 3.81/2.95 deg, phi "
       "2.19/1.17 deg, with [operator] drift_m; docs/simulator.md C3/C4)")


@dataclass(frozen=True)
class Input:
    """One protocol input: nominal value (SI), tolerance, unit, source."""

    value: float
    tolerance: float
    unit: str
    source: str


# C3's path (docs/simulator.md C3/C4, "The C3 calibration"): a least-squares fit in log space
# of C4's four rms (seed means, seeds 0-2, 40 ft) over a pose x speed x operator-drift grid,
# speed bounded by 4 (the top sine at 0.52 Hz, half the 40 ft line's 1 Hz). The tolerances
# keep all four rms inside their +-30 % bands one input at a time (the grid's neighbours).
ANGLE_COMPENSATION: dict[str, Input] = {
    "pose_q1_m": Input(0.0325, 0.0025, "m", _C4 + ": the pose the path moves about, from mid-stroke (common "
                       "offset; it sets the theta/phi ratio)"),
    "pose_q2_m": Input(0.0325, 0.0025, "m", _C4 + ": as pose_q1_m (the fit is on the common-mode diagonal)"),
    "path_speed": Input(3.0, 0.5, "1", _C4 + ": factor on the path's sine frequencies (0.031-0.13 Hz -> "
                        "0.09-0.39 Hz); it sets the lag error the feedback through the 40 ft line cannot "
                        "remove, so the closed-loop rms"),
}

INPUTS: dict[str, dict[str, Input]] = {"angle_compensation": ANGLE_COMPENSATION}


def defaults(protocol: str) -> dict[str, float]:
    """The nominal values of a protocol's declared inputs, name -> value."""
    return {k: v.value for k, v in INPUTS.get(protocol, {}).items()}
