"""The twin's forward model: a recorded run's master motion replayed through the simulator
with candidate parameters, predicting what the run's sensors saw (slave positions, line
pressures). The masters are driven by their recorded positions (human + motor volumes
at the master node), so the model needs no operator or servo model: any kind of run."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mrlab.protocols import PROTOCOLS, get_protocol
from mrlab.signals import RunSignals
from mrlab.sim import kernel as K
from mrlab.sim.parameters import SimParameters
from mrlab.sim.robot import Robot
from mrlab.twin.params import AXIS_SECTION, LINE_AXES

MIN_SAMPLES = 200
MAX_RATE_JITTER = 0.01  # relative spread of sample intervals accepted as a uniform time base


class Unfittable(ValueError):
    """The run cannot be replayed through the simulator (missing signals, bad time base)."""


@dataclass
class RunInputs:
    """A run's inputs and measurements on one uniform time base, SI.

    master_m (n, 3): master displacement per axis (human + motor, as human-master volume);
    slave_m, line_pa: measured slave positions and line pressures, NaN where not logged;
    moved (3,): master travel range per axis.
    """

    t_s: np.ndarray
    dt_s: float
    master_m: np.ndarray
    slave_m: np.ndarray
    line_pa: np.ndarray
    tubing_length_m: float
    setup: dict
    protocol: str | None
    t_start_s: float = 0.0  # the run's time of the first sample (s since its clock epoch)

    @property
    def moved_m(self) -> np.ndarray:
        return np.ptp(self.master_m, axis=0)


def _setup_for(run: RunSignals) -> tuple[dict, str | None]:
    """The bench set-up of the run: its protocol's (by name, else by kind), else none."""
    name = run.metadata.get("protocol")
    if name:
        try:
            p = get_protocol(name)
            return dict(p.setup), p.name
        except ValueError:
            pass
    kind = run.metadata.get("kind")
    for p in PROTOCOLS:
        if p.kind == kind:
            return dict(p.setup), p.name
    return {}, None


def _column(run: RunSignals, name: str, t_s: np.ndarray) -> np.ndarray | None:
    if not run.has(name):
        return None
    t, v = run.signal(name)
    if t.shape[0] < 2:
        return None
    return np.interp(t_s, t, v)


def run_inputs(run: RunSignals, params: SimParameters) -> RunInputs:
    """The inputs the twin replays and the measurements it is fitted to (Unfittable when
    the run has no master and slave signal on a common time base or no line length)."""
    length = run.metadata.get("tubing_length_m")
    try:
        length_m = float(length) if length is not None else float("nan")
    except ValueError:
        length_m = float("nan")
    if not (np.isfinite(length_m) and length_m > 0):
        raise Unfittable("the run has no tubing_length_m: the line model needs its length (mend the run's metadata)")
    base = next((f"master_{a}" for a in LINE_AXES if run.has(f"master_{a}")), None)
    if base is None:
        raise Unfittable("the run has no master_q1/master_q2/master_z signal: nothing drives the lines")
    t_s, _ = run.signal(base)
    if t_s.shape[0] < MIN_SAMPLES:
        raise Unfittable(f"the run has {t_s.shape[0]} master samples; the fit needs at least {MIN_SAMPLES}")
    d = np.diff(t_s)
    dt = float(np.median(d))
    if not dt > 0 or float(np.max(np.abs(d - dt))) > MAX_RATE_JITTER * dt + 1e-9:
        # a non-uniform log is put on a uniform grid at its median interval
        t_s = t_s[0] + dt * np.arange(int((t_s[-1] - t_s[0]) / dt) + 1)
    if not 1e-4 <= dt <= 0.02:
        raise Unfittable(f"sample interval {dt * 1e3:.3g} ms is outside 0.1-20 ms: the lines' dynamics are not resolved")
    n = t_s.shape[0]
    master = np.zeros((n, 3))
    slave = np.full((n, 3), np.nan)
    line = np.full((n, 3), np.nan)
    for i, ax in enumerate(LINE_AXES):
        sec = params[AXIS_SECTION[ax]]
        for name, scale in ((f"master_{ax}", 1.0), (f"motor_{ax}", sec["motor_area_m2"] / sec["human_area_m2"])):
            v = _column(run, name, t_s)
            if v is not None:
                master[:, i] += scale * (v - v[0])
        for arr, name in ((slave, f"slave_{ax}"), (line, f"line{i + 1}")):
            v = _column(run, name, t_s)
            if v is not None:
                arr[:, i] = v
    if np.all(np.isnan(slave)):
        raise Unfittable("the run has no slave_q1/slave_q2/slave_z signal: nothing to fit the twin to")
    setup, proto = _setup_for(run)
    return RunInputs(t_s - t_s[0], dt, master, slave, line, length_m, setup, proto, float(t_s[0]))


def predict(inputs: RunInputs, params: SimParameters, lines: tuple[int, ...] = (0, 1, 2)) -> dict[str, np.ndarray]:
    """Noise-free slave positions, line pressures and load signals (n, 3) of the run's
    master motion through the simulator with `params`, on the `lines` asked for (the others
    stay zero: lines are independent, and the fit pays only for the ones it uses). Friction
    ripple is switched off: its phase along a bench's stroke is unknown, the twin models
    the stroke-average friction. The operator's hand is off (`operator_hand_mass_kg` 0): the
    recorded master positions already are what the hand did."""
    flat = params.replace(angulation_ripple=0.0, insertion_ripple=0.0, operator_hand_mass_kg=0.0)
    robot = Robot(flat, tubing_length_m=inputs.tubing_length_m, seed=0, setup=inputs.setup)
    n = inputs.t_s.shape[0]
    out = np.zeros((n, 3, K.NO))
    sub = robot.substeps(inputs.dt_s)
    zeros = np.zeros((n, 1))
    for i in lines:
        o = np.zeros((n, 1, K.NO))
        hum = np.ascontiguousarray(inputs.master_m[:, i:i + 1])
        K.run_block(robot.state[i:i + 1], robot.lp[i:i + 1], robot.lq[i:i + 1], robot.p[i:i + 1],
                    inputs.dt_s / sub, sub, hum, zeros, zeros, zeros, zeros, o)
        out[:, i] = o[:, 0]
    return {
        "slave": out[:, :, K.O_XS],
        "line": out[:, :, K.O_PM],
        "master": out[:, :, K.O_XH],
        "force": out[:, 2, K.O_FLOAD],
        "deflection": out[:, 2, K.O_DEFL],
    }
