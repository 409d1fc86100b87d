"""The simulated operator following a displayed reference (C3): the handle positions an
operator produces for the intended ones, late by a visuomotor delay, short by a gain
error and off by a slow drift ([operator] in parameters.toml). Pure and causal, one step
per control cycle; the simulator adapter runs it for offline supervised runs and live
sessions alike (`mrlab.devices.sim_adapter`). The hand's impedance on the handle (mass,
stiffness, correction) is the kernel's (`mrlab.sim.kernel`), from the same section."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from mrlab.protocols.waveforms import smoothstep
from mrlab.sim.parameters import SimParameters

FOLLOWED_AXES = (0, 1)  # q1, q2: the angulation handles; the displayed reference is a needle angle
DRIFT_RAMP_S = 3.0  # the drift grows in over this long from rest (the operator starts on the reference)


@dataclass(frozen=True)
class Tracking:
    """How the operator follows: `delay_s` late, `gain` times the intended excursion (from
    the follower's centre), plus
    a common-mode drift of amplitude `drift_m` at `drift_hz` (phase drawn per run)."""

    delay_s: float
    gain: float
    drift_m: float
    drift_hz: float

    def __post_init__(self) -> None:
        for name in ("delay_s", "gain", "drift_m", "drift_hz"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"operator tracking: {name} must be a finite number >= 0, got {v!r}")

    @classmethod
    def from_params(cls, p: SimParameters) -> Tracking:
        return cls(p.operator_visual_delay_s, p.operator_tracking_gain, p.operator_drift_m, p.operator_drift_hz)


class ReferenceFollower:
    """Per cycle: the intended handle positions (q1, q2, z; NaN = not moved by the operator)
    in, the handle set-points the operator makes out. Intended positions are remembered
    with their times; the delayed one is interpolated linearly (held at the first before
    the delay has passed), so any cycle length gives the same path. `centre_m` (q1, q2):
    the pose the path moves about (the protocol's `operator_centre`), reached from
    mid-stroke over `centre_lead_s` as the path's lead-in does; the gain error shortens the
    excursions from it, not the pose itself (a held pose is seen and kept: C4's phi
    open-loop mean is 0.04 deg), and the operator starts at rest where the path starts."""

    def __init__(self, tracking: Tracking, seed: int = 0, centre_m: tuple[float, float] = (0.0, 0.0),
                 centre_lead_s: float = 0.0) -> None:
        self.tracking = tracking
        self.centre_lead_s = float(centre_lead_s)
        if not (math.isfinite(self.centre_lead_s) and self.centre_lead_s >= 0):
            raise ValueError(f"operator: centre_lead_s must be >= 0, got {centre_lead_s!r}")
        self.centre_m = (float(centre_m[0]), float(centre_m[1]))
        if not all(math.isfinite(c) for c in self.centre_m):
            raise ValueError(f"operator: centre_m must be finite, got {centre_m!r}")
        # own stream: the robot's friction ripple and sensor noise draws are not disturbed
        self.drift_phase = float(np.random.default_rng([int(seed), 0x0E7A]).uniform(0.0, 2.0 * math.pi))
        self._hist: deque[tuple[float, float, float]] = deque()

    def drift(self, t_s: float) -> float:
        tr = self.tracking
        grow = min(max(t_s, 0.0) / DRIFT_RAMP_S, 1.0)
        return tr.drift_m * grow * math.sin(2.0 * math.pi * tr.drift_hz * t_s + self.drift_phase)

    def step(self, t_s: float, intended: tuple[float, float, float]) -> tuple[float, float, float]:
        """Handle set-points at `t_s` for the intended positions given at `t_s` (times
        must not decrease). Axes outside FOLLOWED_AXES pass unchanged."""
        q1, q2 = intended[0], intended[1]
        hist = self._hist
        if hist and t_s < hist[-1][0]:
            raise ValueError(f"operator: time went back from {hist[-1][0]} to {t_s} s")
        hist.append((t_s, q1, q2))
        tr = self.tracking
        td = t_s - tr.delay_s
        while len(hist) > 2 and hist[1][0] <= td:
            hist.popleft()
        a = hist[0]
        if td <= a[0] or len(hist) == 1:
            d1, d2 = a[1], a[2]
        else:
            b = hist[1]
            w = (td - a[0]) / (b[0] - a[0]) if b[0] > a[0] else 1.0
            w = min(w, 1.0)
            d1, d2 = a[1] + w * (b[1] - a[1]), a[2] + w * (b[2] - a[2])
        dr = self.drift(t_s)
        c1, c2 = self.centre_m
        if self.centre_lead_s > 0 and td < self.centre_lead_s:  # the pose is being reached: its share so far
            w = float(smoothstep(np.array(max(td, 0.0) / self.centre_lead_s)))
            c1, c2 = w * c1, w * c2
        out1 = c1 + tr.gain * (d1 - c1) + dr if d1 == d1 else q1
        out2 = c2 + tr.gain * (d2 - c2) + dr if d2 == d2 else q2
        return out1, out2, intended[2]
