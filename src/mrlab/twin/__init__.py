"""The digital twin of a rig: the simulator's physical parameters estimated from a bench
run with confidence intervals (`fit_run`), a run of the same inputs through the fitted
simulator, and the drift of a rig's parameters over time."""

from mrlab.twin.fit import Estimate, FitResult, fit_run
from mrlab.twin.forward import Unfittable
from mrlab.twin.params import PHYSICAL, PhysicalParameter

__all__ = ["Estimate", "FitResult", "PHYSICAL", "PhysicalParameter", "Unfittable", "fit_run"]
