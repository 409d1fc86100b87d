"""mrlab: the lab data system of the MR-safe hydrostatic master-slave needle robot."""

__version__ = "0.1.0"
