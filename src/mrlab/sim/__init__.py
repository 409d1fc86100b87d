"""Physics simulator of the hydrostatic master-slave needle robot.

`Robot(params=None, *, tubing_length_m, seed=0)` steps in real time (`step(dt_s, Command)
-> Sample`); `simulate(protocol, *, tubing_length_m=None, ...) -> RunSignals` runs a
protocol in batch, on the protocol's own bench line unless a length is given. Parameters
live in one file, `params.toml` (`SimParams.load`).
"""

from mrlab.sim.control import AngleController, PressureFaultMonitor, angle_jacobian, angle_to_actuator
from mrlab.sim.params import SimParams, line_geometry
from mrlab.sim.robot import Command, Robot, Sample, Setup
from mrlab.sim.runner import simulate

__all__ = [
    "AngleController", "Command", "PressureFaultMonitor", "Robot", "Sample", "Setup", "SimParams",
    "angle_jacobian", "angle_to_actuator", "line_geometry", "simulate",
]
