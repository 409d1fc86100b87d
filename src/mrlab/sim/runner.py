"""Batch runs: a protocol through the simulated robot into `RunSignals` (pure, no I/O).

Open-loop protocols run the kernel in one block per bench setup. Supervised ones (C2
fault fixture, C3 angle compensation) run through the live session's own controller on
the simulator adapter (`mrlab.sim.supervised`), cycle by cycle in simulated time: one
supervisor, one set of control laws, with their real filtering and latency.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mrlab import progress, topic_names
from mrlab.constants import DEFAULT_RATE_HZ
from mrlab.kinds import check_kind
from mrlab.protocols import Protocol, Reference, get_protocol
from mrlab.signals import RunSignals, TopicFrame
from mrlab.sim import kernel as K
from mrlab.sim.parameters import SimParameters, coerce
from mrlab.sim.robot import Robot

MODE_MANUAL, MODE_DIGITAL, MODE_HYBRID, MODE_COLLABORATIVE = 0, 1, 2, 3
_PROGRESS_BLOCK = 1 << 14  # kernel cycles between progress reports (16 s of a 1 kHz run)
_IMU_FIELDS = {"imu_qw": "qw", "imu_qx": "qx", "imu_qy": "qy", "imu_qz": "qz", "imu_theta": "theta_rad", "imu_phi": "phi_rad",
               "imu_theta_ref": "theta_ref_rad", "imu_phi_ref": "phi_ref_rad"}  # fmt: skip


def _event(t_s: float, kind: str, text: str, severity: str = "info", duration_s: float = 0.0) -> dict[str, Any]:
    return {"topic": topic_names.EVENTS, "t_ns": int(round(t_s * 1e9)), "kind": kind, "severity": severity,
            "text": text, "duration_s": float(duration_s), "source": "simulator"}


class _Recorder:
    """Accumulates kernel outputs and sensor readings block by block."""

    def __init__(self, robot: Robot, n: int) -> None:
        self.robot = robot
        self.out = np.zeros((n, 3, K.NO))
        self.cols: dict[str, list[np.ndarray]] = {}
        self.k = 0

    def run(self, ref_arrays: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float], a: int, b: int) -> NDArray[np.float64]:
        """Kernel cycles [a, b), `_PROGRESS_BLOCK` at a time so `mrlab.progress` hears how
        far the run got (the kernel's state carries over: the same samples as one call)."""
        hum, hmode, mref, pref, ploop, dt = ref_arrays
        n = self.out.shape[0]
        for c in range(a, b, _PROGRESS_BLOCK):
            d = min(b, c + _PROGRESS_BLOCK)
            self.robot.advance(dt, hum[c:d], hmode[c:d], mref[c:d], pref[c:d], ploop[c:d], self.out[c:d])
            if d - a >= _PROGRESS_BLOCK or d == n:
                progress.report("simulate", d, n, "samples")
        return self.out[a:b]

    def measure(self, a: int, b: int) -> dict[str, np.ndarray]:
        m = self.robot.sensors.measure(self.out[a:b])
        for name, v in m.items():
            self.cols.setdefault(name, []).append(v)
        return m

    def columns(self) -> dict[str, np.ndarray]:
        return {k: np.concatenate(v) for k, v in self.cols.items()}


def _mode(ref: Reference) -> int:
    human = bool(np.any(ref.human != 0))
    motor = bool(np.any(ref.motor_m != 0)) or ref.angle_ref_rad is not None
    if human and motor:
        return MODE_COLLABORATIVE
    return MODE_DIGITAL if motor else MODE_MANUAL


def simulate(
    protocol: str | Protocol,
    *,
    tubing_length_m: float | tuple[float, float, float] | None = None,
    seed: int = 0,
    params: SimParameters | None = None,
    rate_hz: float = DEFAULT_RATE_HZ,
) -> RunSignals:
    """Run `protocol` on the simulated robot; samples at `rate_hz` (IMU at its own rate),
    protocol markers and faults on /events, metadata marking the run simulated.
    `tubing_length_m` defaults to the protocol's bench line (`Protocol.line_length_m`:
    the length its published figures were measured through)."""
    proto = get_protocol(protocol) if isinstance(protocol, str) else protocol
    check_kind(proto.kind)
    if tubing_length_m is None:
        tubing_length_m = proto.line_length_m
    params = coerce(params)
    ref = proto.reference(rate_hz)
    events = [_event(m.t_s, m.kind, m.text, duration_s=m.duration_s) for m in ref.markers]
    if _supervised(proto):
        return _run_supervised(proto, ref, tubing_length_m, seed, params, rate_hz, events)
    robot = Robot(params, tubing_length_m=tubing_length_m, seed=seed, setup=proto.setup)
    n = ref.t_s.shape[0]
    dt = 1.0 / rate_hz
    hmode = np.broadcast_to(np.asarray(ref.human_force, dtype=float), (n, 3)).copy()
    ploop = ref.pressure_loop.astype(float)
    mref = ref.motor_m.copy()
    arrays = (ref.human, hmode, mref, ref.pressure_pa, ploop, dt)
    rec = _Recorder(robot, n)

    # bench setup changes split the run into segments
    cuts = sorted({int(round(c.t_s * rate_hz)) for c in ref.setup_changes} | {0, n})
    changes = {int(round(c.t_s * rate_hz)): c for c in ref.setup_changes}
    for a, b in zip(cuts[:-1], cuts[1:]):
        c = changes.get(a)
        if c is not None and c.what == "membrane_x0_m":
            robot.new_membrane(c.value)
        elif c is not None:
            raise ValueError(f"protocol {proto.name}: unknown setup change {c.what!r}")
        rec.run(arrays, a, b)
        rec.measure(a, b)

    cols = rec.columns()
    idx = robot.sensors.imu_times(ref.t_s)
    imu_cols = robot.sensors.imu(rec.out[idx, 0, K.O_XS], rec.out[idx, 1, K.O_XS])
    for i, ax in enumerate(("q1", "q2", "z")):
        cols[f"cmd_{ax}"] = mref[:, i]
        cols[f"cmd_line{i + 1}"] = ref.pressure_pa[:, i]
    cols["ctrl_mode"] = np.full(n, float(_mode(ref)))
    cols["ctrl_fault"] = np.zeros(n)
    cols["ctrl_pressure_loop"] = ploop @ np.array([1.0, 2.0, 4.0])
    cols["ctrl_angle_feedback"] = np.zeros(n)
    return _assemble(proto, ref.t_s, cols, ref.t_s[idx], imu_cols, events, tubing_length_m, seed, params)


def _supervised(proto: Protocol) -> bool:
    sup = proto.supervision
    return sup.get("fault_sigma_pa") is not None or bool(sup.get("angle_feedback"))


def _run_supervised(proto: Protocol, ref: Reference, tubing_length_m: float | tuple[float, float, float], seed: int,
                    params: SimParameters, rate_hz: float, events: list[dict[str, Any]]) -> RunSignals:
    """C2/C3 through the session controller on the simulator adapter (one supervisor)."""
    from mrlab.sim.supervised import (  # deferred: import cycle sim.runner -> sim -> sim.runner
        run_supervised,  # lazy: it builds on the device adapter, which builds on this package
    )

    sup = run_supervised(proto, tubing_length_m=tubing_length_m, seed=seed, params=params, rate_hz=rate_hz)
    for k, kind, severity, text in sup.events:
        events.append(_event(ref.t_s[k], kind, text, severity))
    return _assemble(proto, ref.t_s, sup.columns, ref.t_s[sup.imu_index], sup.imu, events, tubing_length_m, seed, params)


def _assemble(proto: Protocol, t_s: NDArray[np.float64], cols: dict[str, NDArray[np.float64]], imu_t: NDArray[np.float64], imu_cols: dict[str, NDArray[np.float64]],
              events: list[dict[str, Any]], tubing_length_m: float | tuple[float, float, float], seed: int,
              params: SimParameters) -> RunSignals:
    meta = {
        "simulated": "true",
        "protocol": proto.name,
        "kind": proto.kind,
        "tubing_length_m": repr(float(np.mean(tubing_length_m))),
        "fluid": "water",
        "rig": "simulator",
        "seed": str(int(seed)),
        "params": params.to_json(),
        "protocol_params": _json(proto.params),
    }
    run = RunSignals.from_flat(t_s, cols, metadata=meta)
    run.topics[topic_names.NEEDLE_IMU] = TopicFrame(
        np.round(imu_t * 1e9).astype(np.int64), {_IMU_FIELDS[k]: v for k, v in imu_cols.items()}
    )
    run.events = sorted(events, key=lambda e: e["t_ns"])
    return run


def _json(d: Mapping[str, Any]) -> str:
    return json.dumps({k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}, sort_keys=True)
