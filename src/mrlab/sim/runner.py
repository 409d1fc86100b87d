"""Batch runs: a protocol through the simulated robot into `RunSignals` (pure, no I/O).

Open-loop protocols run the kernel in one block per bench setup; closed-loop ones are
supervised here exactly as the session engine would: the C2 fault monitor (block, find
the first threshold crossing, rewind and switch the motor servos to the pressure loop
from the next sample on) and the C3 angle controller at the IMU rate.
"""

from __future__ import annotations

import numpy as np

from mrlab import progress
from mrlab.kinds import check_kind
from mrlab.kinematics import absolute_stroke
from mrlab.protocols import Protocol, Reference, get_protocol
from mrlab.signals import RunSignals, TopicFrame
from mrlab.sim import kernel as K
from mrlab.sim.control import AngleController, PressureFaultMonitor, angle_jacobian, angle_to_actuator
from mrlab.sim.parameters import SimParameters, coerce
from mrlab.sim.robot import Robot
from mrlab.sim.sensors import AngleMap

MODE_MANUAL, MODE_DIGITAL, MODE_HYBRID, MODE_COLLABORATIVE = 0, 1, 2, 3
_FAULT_BLOCK = 250
_PROGRESS_BLOCK = 1 << 14  # kernel cycles between progress reports (16 s of a 1 kHz run)
_IMU_FIELDS = {"imu_qw": "qw", "imu_qx": "qx", "imu_qy": "qy", "imu_qz": "qz", "imu_theta": "theta_rad", "imu_phi": "phi_rad"}  # samples per block while watching for the C2 fault


def _event(t_s: float, kind: str, text: str, severity: str = "info", duration_s: float = 0.0) -> dict:
    return {"topic": "/events", "t_ns": int(round(t_s * 1e9)), "kind": kind, "severity": severity,
            "text": text, "duration_s": float(duration_s), "source": "simulator"}


class _Recorder:
    """Accumulates kernel outputs and sensor readings block by block."""

    def __init__(self, robot: Robot, n: int) -> None:
        self.robot = robot
        self.out = np.zeros((n, 3, K.NO))
        self.cols: dict[str, list[np.ndarray]] = {}
        self.k = 0

    def run(self, ref_arrays, a: int, b: int) -> np.ndarray:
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
    rate_hz: float = 1000.0,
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
    robot = Robot(params, tubing_length_m=tubing_length_m, seed=seed, setup=proto.setup)
    n = ref.t_s.shape[0]
    dt = 1.0 / rate_hz
    hmode = np.broadcast_to(np.asarray(ref.human_force, dtype=float), (n, 3)).copy()
    ploop = ref.pressure_loop.astype(float)
    mref = ref.motor_m.copy()
    arrays = (ref.human, hmode, mref, ref.pressure_pa, ploop, dt)
    rec = _Recorder(robot, n)
    events = [_event(m.t_s, m.kind, m.text, duration_s=m.duration_s) for m in ref.markers]
    fault = np.zeros(n)
    afb = np.zeros(n)
    imu_t: np.ndarray | None = None
    imu_cols: dict[str, np.ndarray] | None = None

    # bench setup changes split the run into segments
    cuts = sorted({int(round(c.t_s * rate_hz)) for c in ref.setup_changes} | {0, n})
    changes = {int(round(c.t_s * rate_hz)): c for c in ref.setup_changes}
    sigma = proto.supervision.get("fault_sigma_pa")
    if sigma is not None:
        mon = PressureFaultMonitor(sigma, lines=(0, 1, 2))
        a = 0
        while a < n:
            b = min(n, a + _FAULT_BLOCK)
            saved = (robot.state.copy(), robot.lp.copy(), robot.lq.copy(), robot.t_s)
            rec.run(arrays, a, b)
            m = robot.sensors.measure(rec.out[a:b])
            lines = np.stack([m["line1"], m["line2"], m["line3"]], axis=1)
            k = mon.first_crossing(lines)
            if k is None:
                for name, v in m.items():
                    rec.cols.setdefault(name, []).append(v)
                a = b
                continue
            robot.state[:], robot.lp[:], robot.lq[:] = saved[0], saved[1], saved[2]
            robot.t_s = saved[3]
            rec.run(arrays, a, a + k + 1)
            for name, v in m.items():
                rec.cols.setdefault(name, []).append(v[: k + 1])
            mask = mon.update(lines[k])
            t_f = ref.t_s[a + k]
            events.append(_event(t_f, "fault", f"line pressure |P| > {sigma:.0f} Pa (mask {mask}): motor servos to pressure loop, 0 gauge", "warning"))
            start = a + k + 1
            ploop[start:] = 1.0
            ref.pressure_pa[start:] = 0.0
            fault[start:] = mask
            if start < n:
                rec.run(arrays, start, n)
                rec.measure(start, n)
            break
    elif proto.supervision.get("angle_feedback"):
        imu_t, imu_cols, afb = _angle_compensation(proto, ref, robot, rec, arrays, rate_hz)
    else:
        for a, b in zip(cuts[:-1], cuts[1:]):
            c = changes.get(a)
            if c is not None and c.what == "membrane_x0_m":
                robot.new_membrane(c.value)
            elif c is not None:
                raise ValueError(f"protocol {proto.name}: unknown setup change {c.what!r}")
            rec.run(arrays, a, b)
            rec.measure(a, b)

    cols = rec.columns()
    if imu_t is None:
        idx = robot.sensors.imu_times(ref.t_s)
        imu_t = ref.t_s[idx]
        imu_cols = robot.sensors.imu(rec.out[idx, 0, K.O_XS], rec.out[idx, 1, K.O_XS])
    for i, ax in enumerate(("q1", "q2", "z")):
        cols[f"cmd_{ax}"] = mref[:, i]
        cols[f"cmd_line{i + 1}"] = ref.pressure_pa[:, i]
    cols["ctrl_mode"] = np.full(n, float(_mode(ref)))
    cols["ctrl_fault"] = fault
    cols["ctrl_pressure_loop"] = ploop @ np.array([1.0, 2.0, 4.0])
    cols["ctrl_angle_feedback"] = afb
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
    run = RunSignals.from_flat(ref.t_s, cols, metadata=meta)
    run.topics["/needle/imu"] = TopicFrame(
        np.round(imu_t * 1e9).astype(np.int64), {_IMU_FIELDS[k]: v for k, v in imu_cols.items()}
    )
    run.events = sorted(events, key=lambda e: e["t_ns"])
    return run


def _json(d) -> str:
    import json

    return json.dumps({k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}, sort_keys=True)


def _angle_compensation(proto: Protocol, ref: Reference, robot: Robot, rec: _Recorder, arrays, rate_hz: float):
    """C3: IMU at its rate -> PI in the angle domain on (FK(human master) - IMU) -> T^-1
    -> motor master setpoints, which add their volume to the human master's.

    Open loop up to the switch time runs as one block; after it, one block per IMU tick.
    """
    sup = proto.supervision
    on_s = float(proto.params["feedback_on_s"])
    ctl = AngleController((sup["kp_theta"], sup["kp_phi"]), (sup["ki_theta"], sup["ki_phi"]), sup["limit_rad"])
    sensors = robot.sensors
    n = ref.t_s.shape[0]
    idx = sensors.imu_times(ref.t_s)
    mref = arrays[2]
    afb = (ref.t_s >= on_s).astype(float)
    k_on = int(np.searchsorted(ref.t_s, on_s))
    dt_imu = 1.0 / sensors.imu_rate_hz
    jac = angle_jacobian(absolute_stroke(0.0), absolute_stroke(0.0))  # T^-1 at mid-stroke
    amap = AngleMap()
    ticks = idx[idx >= k_on]
    first = int(ticks[0]) if ticks.size else n
    rec.run(arrays, 0, min(n, first + 1))
    bounds = list(ticks) + [n]
    for k0, k1 in zip(bounds[:-1], bounds[1:]):
        o = rec.out[k0]
        meas = sensors.imu_angles(amap, o[0, K.O_XS], o[1, K.O_XS])
        # reference: the angle the human master commands under 1:1 transmission
        target = amap(o[0, K.O_XH], o[1, K.O_XH])
        corr = ctl.update(dt_imu, target, meas)
        dq = angle_to_actuator(corr, jac)
        mref[k0 + 1 : k1 + 1, 0] = dq[0]
        mref[k0 + 1 : k1 + 1, 1] = dq[1]
        if k1 + 1 > k0 + 1:
            rec.run(arrays, k0 + 1, min(n, k1 + 1))
    rec.measure(0, n)
    # the IMU stream as recorded: FK of the slave at every tick (the controller's own
    # readings were drawn from the same sensor model)
    imu_cols = sensors.imu(rec.out[idx, 0, K.O_XS], rec.out[idx, 1, K.O_XS])
    return ref.t_s[idx], imu_cols, afb
