"""Foxglove layouts, one per kind: the plots a roboticist wants for the protocol (the same
signals as the kind's Rerun dashboard), the robot in the 3D panel (/tf, /robot/scene of
the Foxglove view of a run) and the event and verdict logs. Pure data (a JSON dict) that
Foxglove imports with "Import layout"; `write_layouts` puts one beside each `.rbl`."""

from __future__ import annotations

import json
from pathlib import Path

from mrlab import topic_names as T
from mrlab.kinds import KINDS, check_kind

_POSITIONS = [("/slave/actuators.q1_m", "slave q1 [m]"), ("/master/human/actuators.q1_m", "master q1 [m]"),
              ("/slave/actuators.q2_m", "slave q2 [m]"), ("/master/human/actuators.q2_m", "master q2 [m]")]
_INSERTION = [("/slave/actuators.z_m", "slave z [m]"), ("/master/human/actuators.z_m", "master z [m]")]
_PRESSURE = [("/lines/pressure.line1_pa", "line1 [Pa]"), ("/lines/pressure.line2_pa", "line2 [Pa]"),
             ("/lines/pressure.line3_pa", "line3 [Pa]")]
_ANGLES = [("/needle/imu.theta_rad", "IMU theta [rad]"), ("/needle/imu.phi_rad", "IMU phi [rad]"),
           ("/needle/imu.theta_ref_rad", "theta reference [rad]"), ("/needle/imu.phi_ref_rad", "phi reference [rad]")]
_FORCES = [("/needle/load.force_n", "needle force [N]"), ("/master/human/force.force_n", "master force [N]")]
_SCAN = [("/scanner/summary.snr", "SNR"), ("/scanner/summary.snr_normalised", "SNR normalised")]

# kind -> plot panels (title, series)
PLOTS: dict[str, list[tuple[str, list[tuple[str, str]]]]] = {
    "angulation": [("positions", _POSITIONS), ("needle angle", _ANGLES), ("line pressures", _PRESSURE)],
    "insertion": [("insertion", _INSERTION), ("forces", _FORCES), ("line pressures", _PRESSURE)],
    "mr_scan": [("image quality", _SCAN)],
    "free": [("positions", _POSITIONS + _INSERTION), ("line pressures", _PRESSURE), ("forces", _FORCES)],
}
_GROUP = {"staircase": "angulation", "trapezoid": "angulation", "chirp": "angulation", "angle_compensation": "angulation",
          "workspace_poses": "angulation", "insertion_steps": "insertion", "insertion_force": "insertion",
          "penetration": "insertion", "virtual_fixture": "insertion", "mr_scan": "mr_scan", "free": "free"}


def _plot(title: str, series: list[tuple[str, str]]) -> dict:
    return {"title": title, "paths": [{"value": v, "label": label, "enabled": True, "timestampMethod": "receiveTime"}
                                      for v, label in series],
            "showLegend": True, "legendDisplay": "floating", "xAxisVal": "timestamp", "isSynced": True}


def layout_for(kind: str) -> dict:
    """The Foxglove layout of `kind`: 3D robot and logs on the left, the plots on the right."""
    check_kind(kind)
    config: dict[str, dict] = {
        "3D!robot": {"followTf": "world", "topics": {T.ROBOT_SCENE: {"visible": True}},
                     "transforms": {"frame:pivot": {"visible": True}, "frame:needle_tip": {"visible": True}},
                     "cameraState": {"distance": 0.6, "perspective": True, "phi": 60, "thetaOffset": 45,
                                     "targetOffset": [0, 0, 0.1]}},
        "Log!events": {"topicToRender": T.EVENTS, "minLogLevel": 1},
        "RawMessages!verdicts": {"topicPath": T.VALIDATION_VERDICTS, "expansion": "all"},
    }
    plots = PLOTS[_GROUP.get(kind, "free")]
    for i, (title, series) in enumerate(plots):
        config[f"Plot!{i}"] = _plot(title, series)
    right: str | dict = "Plot!0"
    for i in range(1, len(plots)):
        right = {"first": right, "second": f"Plot!{i}", "direction": "column", "splitPercentage": 100 * i / (i + 1)}
    left = {"first": "3D!robot", "second": {"first": "Log!events", "second": "RawMessages!verdicts", "direction": "row"},
            "direction": "column", "splitPercentage": 60}
    return {"configById": config, "globalVariables": {}, "userNodes": {}, "playbackConfig": {"speed": 1},
            "layout": {"first": left, "second": right, "direction": "row", "splitPercentage": 40}}


def write_layouts(out_dir) -> list[Path]:
    """`<kind>.foxglove.json` for every kind in `out_dir` (beside the `.rbl` files)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for kind in KINDS:
        p = out / f"{kind}.foxglove.json"
        p.write_text(json.dumps(layout_for(kind), indent=2) + "\n")
        paths.append(p)
    return paths
