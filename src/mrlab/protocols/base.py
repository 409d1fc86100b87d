"""Protocols as data: a name, an experiment kind, parameters, and a function that makes
the reference inputs on a time base. Independent of the simulator: the live-session
engine drives hardware from the same `Reference`."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mrlab.constants import DEFAULT_RATE_HZ
from mrlab.kinds import check_kind


@dataclass(frozen=True)
class Marker:
    """A protocol event on /events: `kind` "protocol" (phase, trial) or "setup"."""

    t_s: float
    text: str
    duration_s: float = 0.0
    kind: str = "protocol"


@dataclass(frozen=True)
class SetupChange:
    """A change on the bench at `t_s`, e.g. a fresh skin phantom with its surface at z."""

    t_s: float
    what: str
    value: float


@dataclass
class Reference:
    """Reference inputs on a uniform time base, per axis (q1, q2, z).

    human (n, 3): bedside master input, m, or N on the axes where `human_force` is True.
    motor_m (n, 3): motorised master position setpoints; pressure_pa (n, 3) and
    pressure_loop (n, 3) the pressure-loop setpoints and selection (C2). angle_ref_rad
    (n, 2): digital joystick reference (theta, phi) for angle compensation (C3), or None.
    """

    t_s: NDArray[np.float64]
    human: NDArray[np.float64]
    human_force: tuple[bool, bool, bool]
    motor_m: NDArray[np.float64]
    pressure_pa: NDArray[np.float64]
    pressure_loop: NDArray[np.float64]
    markers: list[Marker] = field(default_factory=list)
    setup_changes: list[SetupChange] = field(default_factory=list)
    angle_ref_rad: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        n = self.t_s.shape[0]
        for name in ("human", "motor_m", "pressure_pa", "pressure_loop"):
            a = getattr(self, name)
            if a.shape != (n, 3):
                raise ValueError(f"Reference.{name}: need shape ({n}, 3), got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"Reference.{name}: non-finite values")
        if self.angle_ref_rad is not None and self.angle_ref_rad.shape != (n, 2):
            raise ValueError(f"Reference.angle_ref_rad: need shape ({n}, 2), got {self.angle_ref_rad.shape}")

    @classmethod
    def zeros(cls, t_s: ArrayLike, human_force: tuple[bool, bool, bool] = (False, False, False)) -> Reference:
        t = np.asarray(t_s, float)
        z = np.zeros((len(t), 3))
        return cls(t, z.copy(), human_force, z.copy(), z.copy(), z.copy())


Builder = Callable[[NDArray[np.float64], Mapping[str, Any]], Reference]


@dataclass(frozen=True)
class Protocol:
    """A named experiment: kind (kinds.KINDS), the SPECS IDs it serves, duration,
    parameters (SI, overridable), the bench `setup` it needs, `supervision` (closed-loop
    features the runner or session engine must provide: fault sigma, angle feedback
    switch time), and the builder of its reference inputs.

    `line_length_m` is the water line of the bench the figures it serves were published
    for (A6: 40 ft; N2: 15 ft): the simulator's default tubing. `duration_rule`, when
    given, recomputes the duration from the parameters in `with_params`.
    """

    name: str
    kind: str
    description: str
    spec_ids: tuple[str, ...]
    duration_s: float
    params: Mapping[str, Any]
    builder: Builder = field(repr=False)
    setup: Mapping[str, Any] = field(default_factory=dict)
    supervision: Mapping[str, float] = field(default_factory=dict)
    line_length_m: float = 12.192
    duration_rule: Callable[[Mapping[str, Any]], float] | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        check_kind(self.kind)
        if not self.duration_s > 0:
            raise ValueError(f"protocol {self.name}: duration_s must be > 0")
        if not (np.isfinite(self.line_length_m) and self.line_length_m > 0):
            raise ValueError(f"protocol {self.name}: line_length_m must be a positive number")

    def reference(self, rate_hz: float = DEFAULT_RATE_HZ) -> Reference:
        """Reference inputs at `rate_hz` over the protocol's duration."""
        if not (np.isfinite(rate_hz) and 10.0 <= rate_hz <= 100_000.0):
            raise ValueError(f"rate_hz must be in [10, 100000], got {rate_hz!r}")
        n = int(round(self.duration_s * rate_hz))
        t = np.arange(1, n + 1) / rate_hz
        return self.builder(t, self.params)

    def with_params(self, **overrides: Any) -> Protocol:
        """A copy with some parameters changed; unknown names raise ValueError. The
        duration follows the new parameters (`duration_rule`) unless `duration_s` is given."""
        unknown = set(overrides) - set(self.params)
        if unknown:
            raise ValueError(f"protocol {self.name}: unknown parameters {sorted(unknown)}; known: {sorted(self.params)}")
        params = {**self.params, **overrides}
        if "duration_s" not in overrides and self.duration_rule is not None:
            params["duration_s"] = float(self.duration_rule(params))
        duration = params.get("duration_s", self.duration_s)
        return dataclasses.replace(self, params=params, duration_s=float(duration))
