"""Run metadata fields, defined once: key, type, SI unit, description, bounds, and who may
set or mend each. The upload form, the CLI flags, the OpenAPI schema, `RunMeta`, the
catalog mapping and `META_KEYS` are all derived from `META_FIELDS`.

Values are stored as text (the MCAP metadata record `mrlab.run`, the catalog's
`metadata_json`) in SI units; `MetaField.parse` reads text or typed values alike, so a
value read back from the store parses to what was given.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

from mrlab.kinds import KINDS, SCAN_CONFIGURATIONS
from mrlab.units import FT_M

RUN_ID_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$"
TAG_MAX = 64  # run_tags.tag column width


class MetaFieldError(ValueError):
    """A metadata value that cannot be accepted; names the field as the caller spelled it."""

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason


@dataclass(frozen=True)
class MetaField:
    """One run metadata field. `type` is str, float, int, bool or list (of tags).

    `input`: a user may give it with an upload (form, CLI); `editable`: it may be mended
    afterwards (PATCH, `mrlab runs edit`); `affects_verdicts`: a change re-validates the
    run; `column`: the catalog `runs` column that mirrors it; `alias_of`/`to_si`: another
    spelling of a stored field (e.g. feet for metres), converted on input, never stored."""

    key: str
    type: type
    description: str
    unit: str | None = None
    required: bool = False
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    max_length: int | None = None
    choices: tuple[str, ...] | None = None
    pattern: str | None = None
    input: bool = True
    editable: bool = False
    affects_verdicts: bool = False
    column: str | None = None
    cli: tuple[str, ...] = ()
    alias_of: str | None = None
    to_si: float = 1.0

    # -- values ----------------------------------------------------------------

    def parse(self, raw: Any, name: str | None = None) -> Any:
        """The typed value of `raw` (text or typed); None when absent or empty (tags: []).
        MetaFieldError naming `name` (default the key) when it is not acceptable."""
        name = name or self.key
        if raw is None or (isinstance(raw, str) and raw.strip() == ""):
            return [] if self.type is list else None
        try:
            value = _PARSERS[self.type](self, raw)
        except MetaFieldError:
            raise
        except (TypeError, ValueError, OverflowError) as exc:
            raise MetaFieldError(name, f"{raw!r} is not {_NOUN[self.type]}: {exc}") from None
        self._check(value, name)
        return value

    def canonical(self, raw: Any, name: str | None = None) -> tuple[str, Any]:
        """(stored key, value) of `raw` given under this field: an alias's value converted
        to the stored unit and checked against the stored field's bounds too."""
        value = self.parse(raw, name)
        if self.alias_of is None:
            return self.key, value
        target = BY_KEY[self.alias_of]
        if value is not None and self.to_si != 1.0:
            value = value * self.to_si
            target._check(value, name or self.key)
        return target.key, value

    def _check(self, value: Any, name: str) -> None:
        if self.type in (float, int):
            if isinstance(value, float) and not math.isfinite(value):
                raise MetaFieldError(name, f"must be a finite number, got {value!r}")
            for bound, ok, word in ((self.gt, lambda b: value > b, ">"), (self.ge, lambda b: value >= b, ">="),
                                    (self.lt, lambda b: value < b, "<")):
                if bound is not None and not ok(bound):
                    raise MetaFieldError(name, f"must be {word} {bound:g}{' ' + self.unit if self.unit else ''}, "
                                               f"got {value!r}")
        items = value if self.type is list else [value] if self.type is str else []
        for item in items:
            if self.max_length is not None and len(item) > self.max_length:
                raise MetaFieldError(name, f"longer than {self.max_length} characters")
            if self.pattern is not None and not re.match(self.pattern, item):
                raise MetaFieldError(name, f"{item!r} must match {self.pattern}")
            if self.choices is not None and item not in self.choices:
                what = "experiment kind" if self.key == "kind" else "value"
                raise MetaFieldError(name, f"unknown {what} {item!r}; known: {', '.join(self.choices)}")
        if self.type is str and self.required and not value:
            raise MetaFieldError(name, "must not be empty")

    def to_text(self, value: Any) -> str | None:
        """The stored text of a typed value (None when absent)."""
        if value is None or value == []:
            return None
        if self.type is list:
            return ",".join(value)
        if self.type is bool:
            return "true" if value else "false"
        if self.type is float:
            return repr(float(value))
        return str(value)

    def same(self, a: Any, b: Any) -> bool:
        """Whether two typed values are the same fact (floats to 1e-9, tags as sets)."""
        if self.type is list:
            return set(a or []) == set(b or [])
        if self.type is float and a is not None and b is not None:
            return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
        return a == b

    # -- descriptions ------------------------------------------------------------

    def help(self) -> str:
        """One line for a CLI flag or an OpenAPI description, with the unit."""
        unit = f" Unit: {self.unit}." if self.unit else ""
        return f"{self.description}{unit}"

    def json_schema(self) -> dict[str, Any]:
        """JSON Schema of the field's value (as JSON, not as the form's text)."""
        t = {str: "string", float: "number", int: "integer", bool: "boolean"}
        if self.type is list:
            out: dict[str, Any] = {"type": "array", "items": {"type": "string", "maxLength": self.max_length}}
        else:
            out = {"type": t[self.type]}
        if self.key == "clock_epoch_ns" or self.alias_of == "clock_epoch_ns":
            out = {"type": ["integer", "string"]}
        for key, val in (("exclusiveMinimum", self.gt), ("minimum", self.ge), ("exclusiveMaximum", self.lt)):
            if val is not None:
                out[key] = val
        if self.type is str:
            if self.max_length is not None:
                out["maxLength"] = self.max_length
            if self.required:
                out["minLength"] = 1
            if self.choices is not None:
                out["enum"] = list(self.choices)
            if self.pattern is not None:
                out["pattern"] = self.pattern
        out["description"] = self.help()
        if self.unit:
            out["x-unit"] = self.unit
        return out


def _parse_str(f: MetaField, raw: Any) -> str:
    if not isinstance(raw, str):
        raise TypeError(f"expected text, got {type(raw).__name__}")
    return raw.strip()


def _parse_float(f: MetaField, raw: Any) -> float:
    if isinstance(raw, bool):
        raise TypeError("a boolean is not a number")
    return float(raw)


def _parse_int(f: MetaField, raw: Any) -> int:
    if f.key == "clock_epoch_ns" or f.alias_of == "clock_epoch_ns":
        return epoch_ns(raw)
    if isinstance(raw, bool):
        raise TypeError("a boolean is not a number")
    if isinstance(raw, float) and not raw.is_integer():
        raise ValueError("not a whole number")
    return int(raw)


def _parse_bool(f: MetaField, raw: Any) -> bool:
    if isinstance(raw, bool):
        return raw
    text = str(raw).strip().lower()
    if text in ("1", "true", "yes"):
        return True
    if text in ("0", "false", "no"):
        return False
    raise ValueError("use true or false")


def _parse_tags(f: MetaField, raw: Any) -> list[str]:
    items = raw.split(",") if isinstance(raw, str) else list(raw)
    if not all(isinstance(t, str) for t in items):
        raise TypeError("tags are text")
    out: list[str] = []
    for t in (t.strip() for t in items):
        if t and t not in out:
            out.append(t)
    return out


_PARSERS = {str: _parse_str, float: _parse_float, int: _parse_int, bool: _parse_bool, list: _parse_tags}
_NOUN = {str: "text", float: "a number", int: "a whole number", bool: "true or false", list: "a list of tags"}


def epoch_ns(raw: Any) -> int:
    """Unix ns of `raw`: Unix ns (int), Unix s (float or an int below 1e12) or ISO 8601."""
    if isinstance(raw, bool):
        raise TypeError("a boolean is not a time")
    if isinstance(raw, str):
        text = raw.strip()
        try:
            raw = float(text) if ("." in text or "e" in text.lower()) else int(text)
        except ValueError:
            dt = datetime.fromisoformat(text.replace("Z", "+00:00"))
            if dt.tzinfo is None:
                dt = dt.replace(tzinfo=UTC)
            return int(dt.timestamp() * 1e9)
    if isinstance(raw, float):
        if not math.isfinite(raw):
            raise ValueError("not a finite time")
        return int(round(raw * 1e9))
    value = int(raw)
    return value * 10**9 if abs(value) < 10**12 else value


META_FIELDS: tuple[MetaField, ...] = (
    MetaField("rig", str, "Rig or scanner name, e.g. 'bench-a'.", required=True, max_length=128,
              editable=True, affects_verdicts=True, column="rig", cli=("rig",)),
    MetaField("kind", str, "Experiment kind (the protocol the run followed); detected from the signals when absent.",
              choices=tuple(KINDS), editable=True, affects_verdicts=True, column="kind", cli=("kind",)),
    MetaField("tubing_length_m", float, "Water line length (G4: 4.6-13.7 m); sets the length-dependent limits.",
              unit="m", gt=0, lt=100, editable=True, affects_verdicts=True, column="tubing_length_m",
              cli=("tubing-m",)),
    MetaField("tubing_length_ft", float, "Water line length in feet, converted to tubing_length_m.",
              unit="ft", gt=0, lt=330, editable=True, cli=("tubing-ft",), alias_of="tubing_length_m", to_si=FT_M),
    MetaField("angle_feedback_on_s", float,
              "Run time the angle feedback (C3) was switched on, when no ctrl_angle_feedback is logged.",
              unit="s", ge=0, lt=1e7, editable=True, affects_verdicts=True, cli=("feedback-on-s", "angle-feedback-on-s")),
    MetaField("baseline_run", str,
              "Run id of the baseline: the unassisted run for C1, the no-robot scan for M2/M3.",
              max_length=64, pattern=RUN_ID_PATTERN, editable=True, affects_verdicts=True,
              cli=("baseline-run", "baseline")),
    MetaField("configuration", str, "Scanner runs: the robot's configuration during the scan (M2, M3).",
              choices=SCAN_CONFIGURATIONS, editable=True, affects_verdicts=True, cli=("configuration",)),
    MetaField("fluid", str, "Working fluid, e.g. 'water'.", max_length=64, editable=True, column="fluid",
              cli=("fluid",)),
    MetaField("operator", str, "Who ran it.", max_length=128, editable=True, column="operator", cli=("operator",)),
    MetaField("notes", str, "Free text.", max_length=10000, editable=True, column="notes", cli=("notes",)),
    MetaField("tags", list, "Tags, comma-separated in a form, e.g. 'nightly,rig-a'; 'baseline' marks a baseline run.",
              max_length=TAG_MAX, editable=True, affects_verdicts=True, cli=("tags",)),
    MetaField("clock_epoch_ns", int, "Unix time of the log's t = 0 (Unix ns, Unix s or ISO 8601 on input); "
              "fixed at upload: it places every sample in the run file.", unit="ns", cli=("clock-epoch",)),
    MetaField("clock_epoch", int, "Same as clock_epoch_ns.", unit="ns", alias_of="clock_epoch_ns"),
    # set by mrlab itself, never by a form
    MetaField("simulated", bool, "'true' when the simulator produced the run.", input=False, column="simulated"),
    MetaField("protocol", str, "Protocol name the run followed (simulator or live session).", input=False),
    MetaField("session_id", str, "Live session the run was recorded by.", input=False),
    MetaField("format", str, "Format of the uploaded file (csv, parquet, jsonl, mat, mcap, dicom, zip).", input=False),
    MetaField("recovered", bool, "'true' when the readable part of a damaged file was kept.", input=False),
)

BY_KEY: dict[str, MetaField] = {f.key: f for f in META_FIELDS}
STORED: tuple[MetaField, ...] = tuple(f for f in META_FIELDS if f.alias_of is None)
INPUTS: tuple[MetaField, ...] = tuple(f for f in META_FIELDS if f.input)
EDITABLE: tuple[MetaField, ...] = tuple(f for f in META_FIELDS if f.editable)
META_KEYS: dict[str, str] = {f.key: f.help() for f in STORED}


def parse_meta(raw: Mapping[str, Any], *, allowed: tuple[MetaField, ...] = INPUTS) -> dict[str, Any]:
    """Canonical typed values (stored keys only, absent ones left out) of `raw`, whose
    names may be any of `allowed` (aliases converted). MetaFieldError names the field."""
    known = {f.key: f for f in allowed}
    out: dict[str, Any] = {}
    given_by: dict[str, str] = {}
    for name, value in raw.items():
        f = known.get(name)
        if f is None:
            why = "may not be changed" if name in BY_KEY else "unknown field"
            raise MetaFieldError(name, f"{why}; accepted: {', '.join(sorted(known))}")
        key, v = f.canonical(value, name)
        if v is None or v == []:
            continue
        if key in out and not BY_KEY[key].same(out[key], v):
            raise MetaFieldError(name, f"disagrees with {given_by[key]} ({out[key]!r} {BY_KEY[key].unit or ''})")
        out[key], given_by[key] = v, name
    for f in allowed:
        if f.required and f.key not in out:
            raise MetaFieldError(f.key, "required")
    return out


def as_text(values: Mapping[str, Any]) -> dict[str, str]:
    """Stored text of canonical typed values (absent ones left out)."""
    out = {}
    for key, value in values.items():
        text = BY_KEY[key].to_text(value)
        if text is not None:
            out[key] = text
    return out


def from_text(meta: Mapping[str, str]) -> dict[str, Any]:
    """Typed values of the stored fields in `meta` (other keys skipped; a value that does
    not parse, e.g. written by an older version, stays absent)."""
    out: dict[str, Any] = {}
    for f in STORED:
        if f.key in meta:
            try:
                value = f.parse(meta[f.key])
            except MetaFieldError:
                continue
            if value is not None and value != []:
                out[f.key] = value
    return out
