"""Validate a run against a spec: decide the kind, run the check groups that apply,
collect their verdicts. Pure: the caller loads the run, the spec and any baseline."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from mrlab.kinds import KINDS
from mrlab.schemas import registry
from mrlab.signals import RunSignals
from mrlab.validate.checks import CHECKS, Context
from mrlab.validate.detect import detect_kind
from mrlab.validate.spec import Spec
from mrlab.validate.verdict import ValidationResult

if TYPE_CHECKING:
    from mrlab.validate.stream import RunSummary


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
    summary: RunSummary | None = None,
) -> ValidationResult:
    """Every verdict of the spec's check groups that apply to the run's kind.

    `summary`: the run's per-topic figures gathered as it streamed (`validate.stream`),
    with `run` holding only the topics `whole_series_topics` names; then the kind must be
    given or in the metadata (recognising it reads every signal).

    A check whose analysis cannot run on this data (ValueError from the analysis, e.g.
    too few samples) reports each of its verdicts inconclusive with that reason; a check
    whose signals the run lacks reports them not_applicable (see verdict.overall_status).
    """
    if not isinstance(run, RunSignals):
        raise TypeError(f"run must be RunSignals, got {type(run).__name__}")
    if summary is not None and kind is None and run.metadata.get("kind") not in KINDS:
        raise ValueError("a streamed validation needs the run's kind (recognising it reads every signal)")
    k, detected, reason = resolve_kind(run, kind)
    verdicts = []
    cache: dict[Any, Any] = {}
    own = tuple(name for name, g in spec.groups.items() if k in g.kinds)
    for name, group in spec.groups.items():
        if not group.applies_to(k):
            continue
        ctx = Context(run, group, spec, k, baseline, cache=cache, summary=summary)
        try:
            CHECKS[name].fn(ctx)
        except (ValueError, ArithmeticError) as exc:
            ctx.inconclusive_all(f"analysis failed: {exc}", ctx.span())
        verdicts.extend(ctx.out)
    return ValidationResult(k, detected, reason, spec.version, verdicts, own)


NOT_SIGNALS = frozenset({"any sample topic", "mrlab.kinematics", "baseline run"})  # declared needs that are no series


def whole_series_topics(spec: Spec, kind: str) -> frozenset[str] | None:
    """Topics whose whole series the check groups applying to `kind` read (their declared
    signals, less those they read through `Context.digest()` only): what a streamed
    validation keeps of a run; None (keep every topic) when a group declares a need that
    names no signal. A check reading an undeclared signal raises `stream.NotKept`."""

    signals = registry().signals
    out = set()
    for name, group in spec.groups.items():
        if not group.applies_to(kind):
            continue
        cd = CHECKS[name]
        for need in cd.needs + cd.optional:
            if need in NOT_SIGNALS:
                continue
            for s in need.split("|"):
                hit = signals.get(s)
                if hit is None:
                    return None
                if s not in cd.summarised:
                    out.add(hit[0].topic)
    return frozenset(out)
