"""Validate a run against a spec: decide the kind, run the check groups that apply,
collect their verdicts. Pure: the caller loads the run, the spec and any baseline."""

from __future__ import annotations

from typing import Any

from mrlab.kinds import KINDS
from mrlab.signals import RunSignals
from mrlab.validate.checks import CHECKS, Context
from mrlab.validate.detect import detect_kind
from mrlab.validate.spec import Spec
from mrlab.validate.verdict import ValidationResult


def resolve_kind(run: RunSignals, kind: str | None) -> tuple[str, bool, str]:
    """(kind, detected, reason): the argument, else run.metadata['kind'], else recognised."""
    if kind is not None:
        if kind not in KINDS:
            raise ValueError(f"kind: unknown experiment kind {kind!r}; known: {', '.join(KINDS)}")
        return kind, False, "given by the caller"
    meta = run.metadata.get("kind")
    if meta in KINDS:
        return meta, False, "run metadata 'kind'"
    found, why = detect_kind(run)
    prefix = f"metadata kind {meta!r} is unknown; " if meta else "no kind in the metadata; "
    return found, True, prefix + "recognised from the signals: " + why


def validate_run(
    run: RunSignals,
    spec: Spec,
    *,
    kind: str | None = None,
    baseline: RunSignals | None = None,
) -> ValidationResult:
    """Every verdict of the spec's check groups that apply to the run's kind.

    A check whose analysis cannot run on this data (ValueError from the analysis, e.g.
    too few samples) reports each of its verdicts inconclusive with that reason; a check
    whose signals the run lacks reports them not_applicable (see verdict.overall_status).
    """
    if not isinstance(run, RunSignals):
        raise TypeError(f"run must be RunSignals, got {type(run).__name__}")
    k, detected, reason = resolve_kind(run, kind)
    verdicts = []
    cache: dict[Any, Any] = {}
    own = tuple(name for name, g in spec.groups.items() if k in g.kinds)
    for name, group in spec.groups.items():
        if not group.applies_to(k):
            continue
        ctx = Context(run, group, spec, k, baseline, cache=cache)
        try:
            CHECKS[name].fn(ctx)
        except (ValueError, ArithmeticError) as exc:
            ctx.inconclusive_all(f"analysis failed: {exc}", ctx.span())
        verdicts.extend(ctx.out)
    return ValidationResult(k, detected, reason, spec.version, verdicts, own)
