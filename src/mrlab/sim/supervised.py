"""A supervised protocol (C2 fault fixture, C3 angle compensation) run offline: the
session's own `ModeController` on the simulator adapter, stepped in simulated time as
fast as the machine goes. Same construction as a live session (reference, natural mode,
limits, adapter, FK table) and the same cycle as the engine's loop (read, step, write),
so the offline simulator has no supervisor of its own. Core code: the controller lives in
`mrlab.devices.modes`, beside the device port it drives."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mrlab import progress
from mrlab.devices import safety
from mrlab.devices.modes import ModeController, natural_settings, reference_from_protocol
from mrlab.devices.port import MEASURED_SIGNALS, DeviceCommand
from mrlab.devices.sim_adapter import SimAdapter, operator_centre, operator_follows, operator_lead
from mrlab.protocols import Protocol
from mrlab.sim.fktable import fk_table
from mrlab.sim.parameters import SimParameters
from mrlab.sim.sensors import IMU_FIELDS

_PROGRESS_BLOCK = 1 << 14  # cycles between progress reports, as the batch runner
CMD_COLUMNS = ("cmd_q1", "cmd_q2", "cmd_z", "cmd_line1", "cmd_line2", "cmd_line3",
               "ctrl_mode", "ctrl_fault", "ctrl_pressure_loop", "ctrl_angle_feedback")  # fmt: skip


@dataclass
class SupervisedRun:
    """Per-cycle readings (non-IMU), commands and controller state, the IMU at its own
    ticks, and the controller's events as (cycle index, kind, severity, text)."""

    columns: dict[str, np.ndarray]
    imu_index: np.ndarray
    imu: dict[str, np.ndarray]
    events: list[tuple[int, str, str, str]] = field(default_factory=list)


def run_supervised(proto: Protocol, *, tubing_length_m: float | tuple[float, float, float], seed: int,
                   params: SimParameters, rate_hz: float, limits: safety.Limits | None = None) -> SupervisedRun:  # fmt: skip
    """Run `proto` through the session controller on a fresh simulator adapter."""
    limits = limits or safety.Limits()
    ref = reference_from_protocol(proto, rate_hz, limits)
    events: list[tuple[int, str, str, str]] = []
    k = 0

    def emit(kind: str, severity: str, text: str) -> None:
        events.append((k, kind, severity, text))

    ctrl = ModeController(natural_settings(proto), limits, ref, rate_hz=rate_hz, emit=emit, kinematics=fk_table())
    ad = SimAdapter(tubing_length_m=tubing_length_m, seed=seed, params=params,
                    setup=dict(proto.setup) if proto.setup else None, setup_changes=ref.setup_changes,
                    operator=operator_follows(ref), operator_centre_m=operator_centre(proto),
                    operator_lead_s=operator_lead(proto))  # fmt: skip
    ad.configure()
    ad.activate(0.0)
    n = ref.n
    dt = 1.0 / rate_hz
    cmd = DeviceCommand()
    names = [s for s in MEASURED_SIGNALS if s not in IMU_FIELDS]
    rows = np.empty((n, len(names) + len(CMD_COLUMNS)))
    imu_rows: list[list[float]] = []
    imu_idx: list[int] = []
    period_ns = int(round(1e9 / rate_hz))
    for k in range(n):
        t_s = k * period_ns * 1e-9  # the engine's session clock: deadline k in ns, then s
        s = ad.read(t_s, dt)
        ctrl.step(k, t_s, dt, s, cmd)
        ad.write(t_s, dt, cmd)
        row = rows[k]
        row[: len(names)] = [s[name] for name in names]
        row[len(names):] = (cmd.q1_m, cmd.q2_m, cmd.z_m, cmd.line1_pa, cmd.line2_pa, cmd.line3_pa, ctrl.mode_code,
                            ctrl.fault, cmd.pressure_loop, 1 if ctrl.angle_feedback else 0)  # fmt: skip
        if ad.imu_fresh:
            imu_idx.append(k)
            imu_rows.append([s[f] for f in IMU_FIELDS])
        if (k + 1) % _PROGRESS_BLOCK == 0 or k + 1 == n:
            progress.report("simulate", k + 1, n, "samples")
    ad.deactivate()
    ad.shutdown()
    cols = {name: rows[:, i].copy() for i, name in enumerate(list(names) + list(CMD_COLUMNS))}
    imu = np.asarray(imu_rows, dtype=float).reshape(-1, len(IMU_FIELDS))
    idx = np.asarray(imu_idx, dtype=np.int64)
    imu_cols = {f: imu[:, i] for i, f in enumerate(IMU_FIELDS)}
    if ref.angles is not None:  # the digital reference the compensation tracks (C3), logged with the IMU
        imu_cols["imu_theta_ref"] = np.asarray(ref.angles[0])[idx]
        imu_cols["imu_phi_ref"] = np.asarray(ref.angles[1])[idx]
    return SupervisedRun(cols, idx, imu_cols, events)
