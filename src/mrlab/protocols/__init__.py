"""Experiment protocols as data plus functions making their reference inputs; shared by
the simulator and live sessions on hardware."""

from mrlab.protocols.base import Marker, Protocol, Reference, SetupChange
from mrlab.protocols.library import PROTOCOLS, get_protocol

__all__ = ["Marker", "Protocol", "Reference", "SetupChange", "PROTOCOLS", "get_protocol"]
