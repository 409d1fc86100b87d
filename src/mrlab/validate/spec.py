"""Versioned spec files: which checks run for which experiment kinds, their thresholds,
tolerances and analysis parameters, each rule citing the SPECS.md IDs it comes from.

A spec file is TOML (`specs/v<N>.toml`, see specs/README.md). `parse_spec(text)` is pure;
`load_spec(version)` reads the file (the latest version by default).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from mrlab.errors import SpecError
from mrlab.kinds import KINDS
from mrlab.units import SI_UNITS
from mrlab.validate.spec_files import VERSION_RE, spec_versions, specs_dir
from mrlab.validate.spec_ids import KNOWN_SPEC_IDS
from mrlab.validate.verdict import Status

Limit = Literal["min", "max", "within"]
UNITS = SI_UNITS  # a spec states limits in SI (owner: mrlab.units)
_VERSION_RE = VERSION_RE


IMAGE_KINDS = frozenset({"mr_scan"})


@dataclass(frozen=True)
class LengthRule:
    """A threshold that depends on the water line length (G4): `threshold` at each
    `length_m`, linearly interpolated between them ("interpolate") or the value of the
    band a length falls in, [length_m[i], length_m[i + 1]) ("band"); no rule outside.
    `source` says where each point comes from (a SPECS.md/paper figure, or `derived`)."""

    length_m: tuple[float, ...]
    threshold: tuple[float, ...] | tuple[tuple[float, float], ...]
    mode: str  # "interpolate" | "band"
    source: tuple[str, ...]

    def at(self, length_m: float) -> tuple[float, float] | None:
        """(lo, hi) of the rule at a line length, or None outside the table."""
        x = self.length_m
        if not (x[0] - 1e-9 <= length_m <= x[-1] + 1e-9):
            return None
        thr = [t if isinstance(t, tuple) else (t, t) for t in self.threshold]
        i = max(0, min(int(np.searchsorted(x, length_m, side="right")) - 1, len(x) - 1))
        if self.mode == "band" or i == len(x) - 1:
            return thr[i]
        f = (length_m - x[i]) / (x[i + 1] - x[i])
        return (thr[i][0] + f * (thr[i + 1][0] - thr[i][0]), thr[i][1] + f * (thr[i + 1][1] - thr[i][1]))


@dataclass(frozen=True)
class Rule:
    """Pass criterion of one verdict. Accepted: value >= lo - tolerance (min),
    value <= hi + tolerance (max), or both (within). `nominal` is the published figure."""

    check_id: str
    spec_ids: tuple[str, ...]
    unit: str
    limit: Limit
    lo: float  # -inf unless min/within
    hi: float  # +inf unless max/within
    tolerance: float = 0.0
    nominal: float = math.nan
    note: str = ""
    by_length: LengthRule | None = None
    length_m: float | None = None  # set when resolved for a run's line length

    def for_length(self, length_m: float | None) -> Rule | None:
        """This rule at a line length: itself when it does not depend on length (or the
        length is unknown, see `length_note`); None when the length is outside its table."""
        if self.by_length is None or length_m is None:
            return self
        got = self.by_length.at(length_m)
        if got is None:
            return None
        lo, hi = got
        if self.limit == "min":
            hi = math.inf
        elif self.limit == "max":
            lo = -math.inf
        return replace(self, lo=lo, hi=hi, length_m=length_m)

    def judge(self, value: float) -> tuple[Status, float, float]:
        """(status, threshold, margin) of a measured value; the threshold is the
        tolerance-widened bound nearest to the value, the margin positive inside."""
        lo, hi = self.lo - self.tolerance, self.hi + self.tolerance
        if not math.isfinite(value):
            raise ValueError(f"{self.check_id}: cannot judge a non-finite value {value!r}")
        m_lo, m_hi = value - lo, hi - value
        thr, margin = (lo, m_lo) if m_lo <= m_hi else (hi, m_hi)
        return ("pass" if margin >= 0 else "fail"), thr, margin


@dataclass(frozen=True)
class Group:
    """One check function's configuration: the kinds it applies to ("*" = every kind of
    sample run; scan runs, which hold images and no sample streams, only by name), its
    analysis parameters and the rules of the verdicts it emits."""

    name: str
    kinds: tuple[str, ...]
    params: dict[str, Any]
    rules: dict[str, Rule]  # verdict name -> rule

    def applies_to(self, kind: str) -> bool:
        return kind in self.kinds or ("*" in self.kinds and kind not in IMAGE_KINDS)

    def param(self, key: str, default: Any = None) -> Any:
        """A parameter of the group; `default` (a check's documented default, for spec
        files older than the parameter) when the file lacks it, else SpecError."""
        try:
            return self.params[key]
        except KeyError:
            if default is not None:
                return default
            raise SpecError(f"spec group {self.name!r} has no parameter {key!r}") from None


@dataclass(frozen=True)
class Spec:
    """A parsed spec file."""

    version: str
    title: str
    constants: dict[str, float]
    groups: dict[str, Group]
    source: str = ""
    extras: dict[str, Any] = field(default_factory=dict)

    def constant(self, key: str) -> float:
        try:
            return self.constants[key]
        except KeyError:
            raise SpecError(f"spec {self.version} has no constant {key!r}") from None


def _fail(source: str, where: str, what: str) -> SpecError:
    return SpecError(f"{source}: {where}: {what}", file=source, field=where)


def _rule(source: str, gname: str, vname: str, raw: Any) -> Rule:
    where = f"groups.{gname}.verdicts.{vname}"
    if not isinstance(raw, dict):
        raise _fail(source, where, "must be a table")
    unknown = set(raw) - {"spec_ids", "unit", "limit", "threshold", "tolerance", "nominal", "note", "by_length"}
    if unknown:
        raise _fail(source, where, f"unknown keys {sorted(unknown)}")
    ids = raw.get("spec_ids")
    if not isinstance(ids, list) or not all(isinstance(i, str) for i in ids):
        raise _fail(source, where, "spec_ids must be a list of SPECS.md IDs")
    if not ids and not str(raw.get("note", "")).strip():
        raise _fail(source, where, "a rule citing no SPECS.md ID needs a note saying where it comes from")
    bad = [i for i in ids if i not in KNOWN_SPEC_IDS]
    if bad:
        raise _fail(source, where, f"unknown SPECS.md IDs {bad}")
    unit = raw.get("unit")
    if unit not in UNITS:
        raise _fail(source, where, f"unit must be one of {sorted(UNITS)}, got {unit!r}")
    limit = raw.get("limit")
    thr = raw.get("threshold")
    num = (int, float)
    if limit in ("min", "max"):
        if not isinstance(thr, num) or isinstance(thr, bool):
            raise _fail(source, where, f"threshold of a {limit!r} limit must be a number, got {thr!r}")
        lo, hi = (float(thr), math.inf) if limit == "min" else (-math.inf, float(thr))
    elif limit == "within":
        if not (isinstance(thr, list) and len(thr) == 2 and all(isinstance(x, num) for x in thr)):
            raise _fail(source, where, f"threshold of a 'within' limit must be [low, high], got {thr!r}")
        lo, hi = float(thr[0]), float(thr[1])
        if not lo <= hi:
            raise _fail(source, where, f"threshold low {lo} > high {hi}")
    else:
        raise _fail(source, where, f"limit must be 'min', 'max' or 'within', got {limit!r}")
    tol = raw.get("tolerance", 0.0)
    if not isinstance(tol, num) or not math.isfinite(tol) or tol < 0:
        raise _fail(source, where, f"tolerance must be a number >= 0, got {tol!r}")
    nominal = raw.get("nominal", math.nan)
    if not isinstance(nominal, num):
        raise _fail(source, where, f"nominal must be a number, got {nominal!r}")
    by_length = _length_rule(source, where + ".by_length", limit, raw["by_length"]) if "by_length" in raw else None
    return Rule(f"{gname}.{vname}", tuple(ids), unit, limit, lo, hi, float(tol), float(nominal), str(raw.get("note", "")),
                by_length)


def _length_rule(source: str, where: str, limit: str, raw: Any) -> LengthRule:
    """Parse a `by_length` table: length_m (increasing), threshold (one per length, a pair
    for 'within'), mode, and a source for every point."""
    if not isinstance(raw, dict):
        raise _fail(source, where, "must be a table")
    unknown = set(raw) - {"length_m", "threshold", "mode", "source"}
    if unknown:
        raise _fail(source, where, f"unknown keys {sorted(unknown)}")
    num = (int, float)
    x, thr, src = raw.get("length_m"), raw.get("threshold"), raw.get("source")
    if not (isinstance(x, list) and len(x) >= 1 and all(isinstance(v, num) and v > 0 for v in x)):
        raise _fail(source, where + ".length_m", "must be a list of line lengths > 0 (m)")
    if any(b <= a for a, b in zip(x, x[1:])):
        raise _fail(source, where + ".length_m", "must be strictly increasing")
    if not (isinstance(thr, list) and len(thr) == len(x)):
        raise _fail(source, where + ".threshold", f"must hold one threshold per length ({len(x)})")
    if limit == "within":
        if not all(isinstance(t, list) and len(t) == 2 and all(isinstance(v, num) for v in t) and t[0] <= t[1] for t in thr):
            raise _fail(source, where + ".threshold", "a 'within' rule needs [low, high] per length")
        thr_t: tuple[Any, ...] = tuple((float(t[0]), float(t[1])) for t in thr)
    else:
        if not all(isinstance(t, num) and not isinstance(t, bool) and math.isfinite(t) for t in thr):
            raise _fail(source, where + ".threshold", "must be numbers")
        thr_t = tuple(float(t) for t in thr)
    mode = raw.get("mode", "interpolate")
    if mode not in ("interpolate", "band"):
        raise _fail(source, where + ".mode", f"must be 'interpolate' or 'band', got {mode!r}")
    if not (isinstance(src, list) and len(src) == len(x) and all(isinstance(s, str) and s.strip() for s in src)):
        raise _fail(source, where + ".source", "must say where each point comes from (a SPECS.md ID / paper, or 'derived: ...')")
    return LengthRule(tuple(float(v) for v in x), thr_t, mode, tuple(src))


def parse_spec(text: str, *, source: str = "<spec>", known_groups: dict[str, frozenset[str]] | None = None) -> Spec:
    """Parse and check a spec file's text. `known_groups` (group -> verdict names the
    code can emit) defaults to the registered checks; unknown names are a SpecError."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{source}: not valid TOML: {exc}", file=source) from exc
    required: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {}
    if known_groups is None:
        from mrlab.validate.checks import (
            CHECKS,  # deferred: import cycle validate.spec -> validate.checks -> validate.checks.base -> validate.spec
        )

        known_groups = {name: c.verdicts for name, c in CHECKS.items()}
        required = {name: (c.params, c.constants) for name, c in CHECKS.items()}
    version = raw.get("version")
    if not isinstance(version, str) or not _VERSION_RE.match(version):
        raise _fail(source, "version", f"must be a string like 'v1', got {version!r}")
    constants = raw.get("constants", {})
    if not isinstance(constants, dict) or not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in constants.values()
    ):
        raise _fail(source, "constants", "must be a table of numbers")
    groups_raw = raw.get("groups")
    if not isinstance(groups_raw, dict) or not groups_raw:
        raise _fail(source, "groups", "must be a non-empty table of check groups")
    groups: dict[str, Group] = {}
    for gname, g in groups_raw.items():
        where = f"groups.{gname}"
        if gname not in known_groups:
            raise _fail(source, where, f"unknown check group; known: {sorted(known_groups)}")
        if not isinstance(g, dict):
            raise _fail(source, where, "must be a table")
        unknown = set(g) - {"kinds", "params", "verdicts", "note"}
        if unknown:
            raise _fail(source, where, f"unknown keys {sorted(unknown)}")
        kinds = g.get("kinds")
        if not isinstance(kinds, list) or not kinds:
            raise _fail(source, where + ".kinds", "must be a non-empty list of experiment kinds or ['*']")
        bad = [k for k in kinds if k != "*" and k not in KINDS]
        if bad:
            raise _fail(source, where + ".kinds", f"unknown kinds {bad}; known: {sorted(KINDS)}")
        params = g.get("params", {})
        if not isinstance(params, dict):
            raise _fail(source, where + ".params", "must be a table")
        verdicts = g.get("verdicts")
        if not isinstance(verdicts, dict) or not verdicts:
            raise _fail(source, where + ".verdicts", "must be a non-empty table")
        extra = set(verdicts) - known_groups[gname]
        if extra:
            raise _fail(source, where + ".verdicts", f"unknown verdicts {sorted(extra)}; known: {sorted(known_groups[gname])}")
        need_params, need_consts = required.get(gname, ((), ()))
        missing = [k for k in need_params if k not in params]
        if missing:
            raise _fail(source, where + ".params", f"missing {missing}")
        missing = [k for k in need_consts if k not in constants]
        if missing:
            raise _fail(source, "constants", f"missing {missing} (needed by {gname})")
        rules = {v: _rule(source, gname, v, r) for v, r in verdicts.items()}
        groups[gname] = Group(gname, tuple(kinds), dict(params), rules)
    return Spec(version, str(raw.get("title", "")), {k: float(v) for k, v in constants.items()}, groups, source)


def load_spec(version: str | None = None, *, directory: Path | None = None) -> Spec:
    """The spec of `version` (e.g. 'v1'), or the latest one; SpecError if absent or bad."""
    d = directory or specs_dir()
    versions = spec_versions(d)
    if version is None:
        if not versions:
            raise SpecError(f"no spec files (v<N>.toml) in {d}", file=str(d))
        version = versions[-1]
    if not _VERSION_RE.match(version) or version not in versions:
        raise SpecError(f"unknown spec version {version!r}; available: {versions}", field="version")
    path = d / f"{version}.toml"
    spec = parse_spec(path.read_text(encoding="utf-8"), source=str(path))
    if spec.version != version:
        raise SpecError(f"{path}: file declares version {spec.version!r}, name says {version!r}", file=str(path))
    return spec
