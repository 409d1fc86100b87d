"""The twin as a run: the recorded master motion replayed through the fitted simulator
(with the fitted sensor offsets), on the real run's time base, stored beside it in the
catalog (`runs.twin_of` = the real run) with the fit in its metadata (`twin_fit`)."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from mrlab import topic_names
from mrlab.signals import RunSignals, TopicFrame
from mrlab.sim.sensors import imu_reading, mount_quaternion, needle_pose
from mrlab.twin import forward as M
from mrlab.twin.fit import FitResult
from mrlab.twin.params import LINE_AXES

TWIN_TAG = "twin"


def twin_signals(real: RunSignals, fit: FitResult) -> RunSignals:
    """The real run's inputs through the fitted parameters: masters as recorded, slaves,
    line pressures and the IMU as the twin predicts them (noise-free, offsets added)."""

    inputs = M.run_inputs(real, fit.params)
    pred = M.predict(inputs, fit.params)
    cols: dict[str, np.ndarray] = {}
    for i, ax in enumerate(LINE_AXES):
        if real.has(f"master_{ax}"):
            t, v = real.signal(f"master_{ax}")
            cols[f"master_{ax}"] = np.interp(inputs.t_s + inputs.t_start_s, t, v)
        if real.has(f"motor_{ax}"):
            t, v = real.signal(f"motor_{ax}")
            cols[f"motor_{ax}"] = np.interp(inputs.t_s + inputs.t_start_s, t, v)
        cols[f"slave_{ax}"] = pred["slave"][:, i] + fit.offsets.get(f"slave_{ax}", 0.0)
        cols[f"line{i + 1}"] = pred["line"][:, i] + fit.offsets.get(f"line{i + 1}", 0.0)
    if real.has("needle_force"):
        cols["needle_force"] = pred["force"]
    meta = {
        "simulated": "true", "rig": real.metadata.get("rig", "unknown"), "kind": real.metadata.get("kind", ""),
        "tubing_length_m": repr(inputs.tubing_length_m), "params": fit.params.to_json(),
        "twin_fit": json.dumps(fit_json(fit)), "tags": TWIN_TAG,
    }
    if inputs.protocol:
        meta["protocol"] = inputs.protocol
    meta = {k: v for k, v in meta.items() if v != ""}
    twin = RunSignals.from_flat(inputs.t_s + inputs.t_start_s, cols, t0_ns=real.t0_ns, metadata=meta)
    imu_t = inputs.t_s[:: max(1, int(round(0.01 / inputs.dt_s)))]  # the IMU at 100 Hz
    pose = needle_pose(np.interp(imu_t, inputs.t_s, cols["slave_q1"]), np.interp(imu_t, inputs.t_s, cols["slave_q2"]))

    got = {e.name: e.value for e in fit.estimates if e.kind == "offset" and e.value is not None}
    mount = mount_quaternion(got.get("sensors_imu_mount_x_rad", fit.params.sensors_imu_mount_x_rad),
                             got.get("sensors_imu_mount_y_rad", fit.params.sensors_imu_mount_y_rad))
    bias = (got.get("sensor_imu_theta_bias_rad", 0.0), got.get("sensor_imu_phi_bias_rad", 0.0))
    qw, qx, qy, qz, th, ph = imu_reading(pose["imu_qw"], pose["imu_qx"], pose["imu_qy"], pose["imu_qz"], mount, bias,
                                         0.0, 0.0)
    pose = {"imu_qw": qw, "imu_qx": qx, "imu_qy": qy, "imu_qz": qz, "imu_theta": th, "imu_phi": ph}
    names = {"imu_qw": "qw", "imu_qx": "qx", "imu_qy": "qy", "imu_qz": "qz", "imu_theta": "theta_rad", "imu_phi": "phi_rad"}
    twin.topics[topic_names.NEEDLE_IMU] = TopicFrame(real.t0_ns + np.round((imu_t + inputs.t_start_s) * 1e9).astype(np.int64),
                                            {names[k]: v for k, v in pose.items()})
    return twin


def fit_json(fit: FitResult) -> dict[str, Any]:
    """The fit as a JSON object: numpy scalars as Python numbers, non-finite floats as null."""
    return {k: _jsonable(v) for k, v in fit.to_dict().items()}


def _jsonable(v: object) -> object:
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, float) and not np.isfinite(v):
        return None
    if hasattr(v, "item"):
        return v.item()
    return v


def difference_signals(real: RunSignals, twin: RunSignals) -> RunSignals:
    """real - twin of every slave, line and IMU angle signal both carry, on the twin's
    time base (the replay's third row: where and how the rig departs from its twin)."""
    cols: dict[str, np.ndarray] = {}
    t_base: np.ndarray | None = None
    for name in [f"slave_{a}" for a in LINE_AXES] + [f"line{i}" for i in (1, 2, 3)]:
        if real.has(name) and twin.has(name):
            t_t, v_t = twin.signal(name)
            t_r, v_r = real.signal(name)
            t_base = t_t if t_base is None else t_base
            cols[name] = np.interp(t_base, t_r, v_r) - np.interp(t_base, t_t, v_t)
    if t_base is None:
        raise M.Unfittable("real and twin runs share no slave or line signal")
    return RunSignals.from_flat(t_base, cols, t0_ns=twin.t0_ns, metadata={"simulated": "true", "kind": twin.metadata.get("kind", "")})
