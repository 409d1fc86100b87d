"""What a check function receives and how it emits verdicts.

A check is `fn(ctx) -> None` that reads columns from `ctx.run` (pure RunSignals),
measures, and appends verdicts through `ctx.judge` / `ctx.inconclusive`; the rule of each
verdict (threshold, tolerance, unit, spec IDs) comes from the spec group, so changing a
threshold is a new spec version, never a code change.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from mrlab.schemas import registry
from mrlab.signals import RunSignals
from mrlab.validate.spec import Group, Rule, Spec
from mrlab.validate.stream import NotKept, summarize
from mrlab.validate.verdict import Verdict

if TYPE_CHECKING:
    from mrlab.validate.stream import RunSummary

NAN = float("nan")
Window = tuple[float, float]


@dataclass
class Context:
    """One check group's view of the run being validated. `summary`: the run's per-topic
    figures gathered as it streamed (`validate.stream`); `run` then holds only the topics
    whose whole series the checks of its kind need. Without one, `digest()` derives it
    from `run` (once per validation, through `cache`)."""

    run: RunSignals
    group: Group
    spec: Spec
    kind: str
    baseline: RunSignals | None = None
    out: list[Verdict] = field(default_factory=list)
    cache: dict[str, Any] = field(default_factory=dict)
    summary: RunSummary | None = None

    # -- signals -----------------------------------------------------------------------
    def digest(self) -> RunSummary:
        """Every sample topic's figures (clock, extremes, flat tops): `summary`, or the
        run's own, derived once."""
        if self.summary is not None:
            return self.summary
        got = self.cache.get("summary")
        if got is None:

            got = self.cache["summary"] = summarize(self.run)
        return got

    def _has(self, signal: str) -> bool:
        if self.summary is None:
            return self.run.has(signal)
        hit = registry().signals.get(signal)
        if hit is None:
            return False
        summ = self.summary.topics.get(hit[0].topic)
        return summ is not None and hit[1].name in summ.columns

    def has(self, *signals: str) -> bool:
        return all(self._has(s) for s in signals)

    def missing(self, *signals: str) -> list[str]:
        return [s for s in signals if not self._has(s)]

    def sig(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(t_s, values) of a signal by flat name; each topic's time column is converted
        to seconds once and shared through `cache` (one cache for all groups of a run)."""
        hit = registry().signals.get(name)
        frame = self.run.topics.get(hit[0].topic) if hit else None
        if hit is None or frame is None or hit[1].name not in frame.columns:
            if self.summary is not None and self._has(name):

                raise NotKept(f"check {self.group.name} read {name}, whose topic the streamed validation did not keep")
            return self.run.signal(name)  # raises the KeyError that names what is missing
        key = "t:" + hit[0].topic
        t = self.cache.get(key)
        if t is None:
            t = self.cache[key] = (frame.t_ns - self.run.t0_ns) / 1e9
        return t, frame.columns[hit[1].name]

    def param(self, key: str, default: Any = None) -> Any:
        return self.group.param(key, default)

    def span(self) -> Window:
        """Whole-run time window (over every topic)."""
        lo, hi = math.inf, -math.inf
        if self.summary is not None:
            for ts in self.summary.topics.values():
                if ts.n:
                    lo, hi = min(lo, ts.start_s), max(hi, ts.end_s)
            return (lo, hi) if lo <= hi else (NAN, NAN)
        for fr in self.run.topics.values():
            if len(fr):
                lo = min(lo, (fr.t_ns[0] - self.run.t0_ns) / 1e9)
                hi = max(hi, (fr.t_ns[-1] - self.run.t0_ns) / 1e9)
        return (lo, hi) if lo <= hi else (NAN, NAN)

    # -- verdicts ----------------------------------------------------------------------
    def wants(self, name: str) -> bool:
        return name in self.group.rules

    def line_length_m(self) -> float | None:
        """The run's water line length (metadata `tubing_length_m`), None if unknown."""
        raw = self.run.metadata.get("tubing_length_m")
        try:
            v = float(raw) if raw not in (None, "") else None
        except (TypeError, ValueError):
            return None
        return v if v is not None and math.isfinite(v) and v > 0 else None

    def rule(self, name: str) -> tuple[Rule | None, dict[str, Any], str]:
        """(rule at this run's line length, details saying how it was chosen, why none
        applies). A length rule with no length known falls back to the file's base figure."""
        rule = self.group.rules.get(name)
        if rule is None or rule.by_length is None:
            return rule, {}, ""
        length = self.line_length_m()
        if length is None:
            return rule, {"line_length_m": None, "length_rule": "line length unknown: the base (published) threshold"}, ""
        got = rule.for_length(length)
        x = rule.by_length.length_m
        if got is None:
            return None, {"line_length_m": length}, (f"no {rule.check_id} rule for a {length:.3g} m line: "
                                                      f"the spec's table covers {x[0]:.3g}-{x[-1]:.3g} m")
        return got, {"line_length_m": length, "length_rule": f"{rule.by_length.mode} over {list(x)} m"}, ""

    def judge(
        self,
        name: str,
        value: float,
        window: Window,
        *,
        details: dict[str, Any] | None = None,
        reason: str = "",
        suffix: str = "",
    ) -> Verdict | None:
        """Compare `value` with the rule `name`; a non-finite value is inconclusive.
        `suffix` qualifies the check id (e.g. '@/slave/actuators' for a per-topic check)."""
        rule, how, none_why = self.rule(name)
        if rule is None:
            if none_why:
                return self.inconclusive(name, none_why, window, value=value, details={**(details or {}), **how}, suffix=suffix)
            return None
        value = float(value)
        det = {"nominal": rule.nominal, "tolerance": rule.tolerance, **how, **(details or {})}
        if not math.isfinite(value):
            return self.inconclusive(name, reason or "no finite value could be measured", window, details=details, suffix=suffix)
        status, thr, margin = rule.judge(value)
        if status == "fail" and not reason:
            side = "below" if thr == rule.lo - rule.tolerance else "above"
            u = "" if rule.unit == "1" else f" {rule.unit}"
            ids = f" ({', '.join(rule.spec_ids)})" if rule.spec_ids else ""
            reason = f"{value:.4g}{u} is {side} the limit {thr:.4g}{u}{ids}"
        v = Verdict(
            rule.check_id + suffix, rule.spec_ids, status, value, thr, rule.unit, margin,
            window[0], window[1], reason, self.spec.version, det,
        )
        self.out.append(v)
        return v

    def emit(
        self,
        name: str,
        status: str,
        value: float,
        window: Window,
        reason: str,
        *,
        details: dict[str, Any] | None = None,
        suffix: str = "",
    ) -> Verdict | None:
        """A verdict whose status the check decides itself (e.g. fail: a fault that was
        never raised); threshold and unit still come from the rule."""
        rule = self.rule(name)[0] or self.group.rules.get(name)
        if rule is None:
            return None
        thr = rule.lo - rule.tolerance if rule.limit == "min" else rule.hi + rule.tolerance
        v = Verdict(
            rule.check_id + suffix, rule.spec_ids, status, value, thr, rule.unit, NAN,  # type: ignore[arg-type]
            window[0], window[1], reason, self.spec.version, dict(details or {}),
        )
        self.out.append(v)
        return v

    def inconclusive(
        self,
        name: str,
        reason: str,
        window: Window = (NAN, NAN),
        *,
        value: float = NAN,
        details: dict[str, Any] | None = None,
        suffix: str = "",
    ) -> Verdict | None:
        rule = self.rule(name)[0] or self.group.rules.get(name)
        if rule is None:
            return None
        thr = rule.lo - rule.tolerance if rule.limit == "min" else rule.hi + rule.tolerance
        v = Verdict(
            rule.check_id + suffix, rule.spec_ids, "inconclusive", value, thr, rule.unit, NAN,
            window[0], window[1], reason, self.spec.version, dict(details or {}),
        )
        self.out.append(v)
        return v

    def inconclusive_all(self, reason: str, window: Window = (NAN, NAN), *, names: list[str] | None = None) -> None:
        """Every (or the listed) verdict of this group inconclusive for one reason."""
        for name in names or list(self.group.rules):
            if not any(v.check_id == f"{self.group.name}.{name}" for v in self.out):
                self.inconclusive(name, reason, window)

    def not_applicable(self, name: str, missing: list[str] | tuple[str, ...], *, suffix: str = "", why: str = "") -> Verdict | None:
        """The run lacks the signals verdict `name` reads: not_applicable, naming them
        (`a|b` = any one of a, b). `why` adds context; with no `missing` it is the whole
        reason (an every-kind check this protocol does not exercise)."""
        rule = self.rule(name)[0] or self.group.rules.get(name)
        if rule is None:
            return None
        thr = rule.lo - rule.tolerance if rule.limit == "min" else rule.hi + rule.tolerance
        names = ", ".join(" or ".join(m.split("|")) for m in missing)
        v = Verdict(
            rule.check_id + suffix, rule.spec_ids, "not_applicable", NAN, thr, rule.unit, NAN, NAN, NAN,
            (f"signals absent: {names}" + (f" ({why})" if why else "")) if missing else why, self.spec.version,
            {"missing": list(missing)},
        )
        self.out.append(v)
        return v

    def not_applicable_all(self, missing: list[str] | tuple[str, ...], *, names: list[str] | None = None, why: str = "") -> None:
        """Every (or the listed) verdict of this group not applicable: signals absent."""
        for name in names or list(self.group.rules):
            if not any(v.check_id == f"{self.group.name}.{name}" for v in self.out):
                self.not_applicable(name, missing, why=why)

    def require(self, *signals: str, names: list[str] | None = None) -> bool:
        """True if every signal is present (`a|b`: either); else all (or `names`)
        verdicts not_applicable, naming the absent ones."""
        miss = [s for s in signals if not any(self._has(x) for x in s.split("|"))]
        if miss:
            self.not_applicable_all(miss, names=names)
            return False
        return True


@dataclass(frozen=True)
class CheckDef:
    """A registered check group: its function, the verdict names it can emit, the
    signals it reads (documentation and the report of what each check needs) and the
    spec parameters and constants it requires (checked when a spec file is loaded)."""

    fn: Callable[[Context], None]
    verdicts: frozenset[str]
    needs: tuple[str, ...]
    optional: tuple[str, ...] = ()
    params: tuple[str, ...] = ()  # keys the spec group's params must hold
    constants: tuple[str, ...] = ()  # spec constants the check reads
    summarised: tuple[str, ...] = ()  # signals it reads only through `Context.digest()` (no whole series)


def pick_axis(ctx: Context, prefix: str = "master_", axes: tuple[str, ...] = ("q1", "q2")) -> str | None:
    """The angulation axis whose `prefix` signal moves the most (None if none present)."""
    best, best_range = None, -1.0
    for ax in axes:
        if ctx.has(prefix + ax):
            _, x = ctx.sig(prefix + ax)
            x = x[np.isfinite(x)]
            r = float(np.ptp(x)) if x.size else 0.0
            if r > best_range:
                best, best_range = ax, r
    return best
