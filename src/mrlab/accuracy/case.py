"""What one accuracy case is: a kind, generator parameters, the known truth of each
verdict it should measure, the statuses it must (or must not) reach, and a grid region."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Expect:
    """The true value of one verdict (SI, the verdict's unit) and the accuracy the
    estimator is held to: |measured - value| <= max(abs_tol, rel_tol * |value|).
    `asserted` False: outside the estimator's model (e.g. a resonance a first-order fit
    cannot represent), measured and reported but not held to the tolerance."""

    value: float
    abs_tol: float = 0.0
    rel_tol: float = 0.0
    asserted: bool = True

    @property
    def tolerance(self) -> float:
        return max(self.abs_tol, self.rel_tol * abs(self.value))

    def relative(self) -> bool:
        """Errors of this metric are reported relative to the truth (a rel_tol is set)."""
        return self.rel_tol > 0 and self.value != 0

    def within(self, measured: float) -> bool:
        return math.isfinite(measured) and abs(measured - self.value) <= self.tolerance + 1e-15


@dataclass(frozen=True)
class Case:
    """One generated log with known truth.

    kind: the experiment kind uploaded with the log (may deliberately be the wrong one).
    name: unique, stable id (used in reports and test ids).
    region: grid region label; bias and spread are aggregated per (kind, check, region).
    params: the generator's parameters (JSON-friendly values).
    truth: check_id (e.g. 'frequency_response.bandwidth') -> Expect.
    status: check_id -> the status the verdict must have ('pass', 'fail', 'inconclusive').
    must_not_pass: check ids whose verdict may be anything but 'pass' (nonsense input).
    quick: part of the bounded grid run by default (the rest is the `-m slow` grid).
    seed: noise seed; module: filled in by the registry (the kind module that owns it).
    """

    kind: str
    name: str
    region: str
    params: Mapping[str, Any]
    truth: Mapping[str, Expect] = field(default_factory=dict)
    status: Mapping[str, str] = field(default_factory=dict)
    must_not_pass: tuple[str, ...] = ()
    quick: bool = False
    seed: int = 0
    module: str = ""


@dataclass(frozen=True)
class Sample:
    """A generated log as a rig would upload it: file bytes, file name, upload metadata
    (the form fields: kind, tubing_length_m, ...; strings or numbers)."""

    data: bytes
    filename: str
    metadata: Mapping[str, Any]
