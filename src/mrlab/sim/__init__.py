"""Physics simulator of the hydrostatic master-slave needle robot.

`Robot(params=None, *, tubing_length_m, seed=0)` steps in real time (`step(dt_s, Command)
-> Sample`); `simulate(protocol, *, tubing_length_m=None, ...) -> RunSignals` runs a
protocol in batch, on the protocol's own bench line unless a length is given. Parameters
live in one file, `parameters.toml` (nominal, tolerance, unit, source), loaded by
`load_parameters() -> SimParameters`; `SimParameters.replace(**changes)` makes a variant,
and `Robot`, `simulate` and the device adapter accept one.
"""

from mrlab.sim.control import AngleCompensation, AngleController, PressureFaultMonitor
from mrlab.sim.parameters import ParameterInfo, SimParameters, load_parameters, parameter_info
from mrlab.sim.params import line_geometry
from mrlab.sim.robot import Command, Robot, Sample, Setup
from mrlab.sim.runner import simulate

__all__ = [
    "AngleCompensation", "AngleController", "Command", "PressureFaultMonitor", "Robot", "ParameterInfo", "Sample", "Setup", "SimParameters",
    "line_geometry", "load_parameters", "parameter_info", "simulate",
]
