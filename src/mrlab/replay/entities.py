"""The dashboard data layout: entity paths, display units and which run signals feed
them. The exporter writes these paths and the blueprints look at them, so both import
this one table. Display units (mm, kPa, deg) are for reading plots; data stay SI elsewhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

TIMELINE = "time"  # seconds since the run's clock epoch (t = 0), a duration timeline
# absolute time (clock epoch + t), named as Rerun's MCAP loader names a raw MCAP's log time
LOG_TIMELINE = "message_log_time"
LABEL_OFFSET_M = 0.02  # pivot label above its point, tip label below: apart when the needle is retracted
APPLICATION_ID = "mrlab"

MM = 1e3  # m -> mm
KPA = 1e-3  # Pa -> kPa
DEG = 180.0 / math.pi  # rad -> deg

AXES = ("q1", "q2", "z")
AXIS_TITLES = {"q1": "angulation cylinder q1", "q2": "angulation cylinder q2", "z": "needle insertion z"}
AXIS_LINE = {"q1": "line1", "q2": "line2", "z": "line3"}  # line i feeds cylinder i


@dataclass(frozen=True)
class Source:
    """One side of the hydrostatic network as plotted: signal prefix, name, colour."""

    key: str
    prefix: str
    title: str
    color: tuple[int, int, int]


SOURCES = (
    Source("slave", "slave_", "slave", (31, 119, 180)),
    Source("master", "master_", "human master", (255, 127, 14)),
    Source("motor", "motor_", "motor master", (44, 160, 44)),
    Source("setpoint", "cmd_", "setpoint", (150, 150, 150)),
)
LINE_COLORS = ((214, 39, 40), (148, 103, 189), (140, 86, 75))
STATUS_COLORS = {"pass": 0x2CA02CFF, "fail": 0xD62728FF, "inconclusive": 0xFF9F1CFF, "not_applicable": 0x9E9E9EFF}
CTRL_MODES = {0: "manual", 1: "digital", 2: "hybrid", 3: "collaborative"}


def path(root: str, *parts: str) -> str:
    """Entity path under a run's root ('' for a single run, the label in a comparison)."""
    return "/" + "/".join(p.strip("/") for p in (root, *parts) if p and p.strip("/"))


def position(root: str, axis: str, source: str) -> str:
    return path(root, "position", axis, source)


TRANSMISSION_ERROR = "error/transmission"  # slave - master, one column per axis


def xy(root: str, pair: str, part: str = "") -> str:
    return path(root, "xy", pair, part)


PRESSURE = "pressure/lines"
PRESSURE_SETPOINT = "pressure/setpoint"
NEEDLE_ANGLE = "needle/angle"
NEEDLE_ANGLE_FK = "needle/angle_fk"
ANGLE_ERROR = "error/angle"
NEEDLE_FORCE = "force/needle"
MASTER_FORCE = "force/master"
NEEDLE_DEFLECTION = "needle/deflection"
CONTROLLER = "controller"
EVENTS = "log/events"
VERDICT_LOG = "log/verdicts"
VERDICT_WINDOWS = "verdicts"
ROBOT = "robot"
SCANNER = "scanner"
NOTES = "log/replay"  # what the exporter could not draw, and why

# XY panels: name -> (reference description, response description, unit)
XY_PAIRS = {
    "q1": ("master q1 (human + motor) [mm]", "slave q1 [mm]", "mm"),
    "q2": ("master q2 (human + motor) [mm]", "slave q2 [mm]", "mm"),
    "z": ("master z (human + motor) [mm]", "slave z [mm]", "mm"),
    "force": ("master force [N]", "needle force [N]", "N"),
}
