"""Column names to signals: `<signal>_<unit>` (e.g. `slave_q1_mm`, `line1_psi`,
`needle_force_N`, `imu_qw`), a time column `t_<unit>`, and rig profiles that map any
other names. Conversion factors to SI are resolved once per column, applied per block."""

from __future__ import annotations

import json
import tomllib
from dataclasses import dataclass
from pathlib import Path

from mrlab import units
from mrlab.errors import BadUpload
from mrlab.schemas import registry

TIME_NAMES = ("t", "time", "timestamp")


@dataclass(frozen=True)
class ColumnMap:
    """How one source column becomes SI: a signal (topic + field) or the time base."""

    source: str
    signal: str  # flat signal name, or "time"
    unit: str  # unit as given in the source
    factor: float  # to SI (time: to seconds)
    topic: str | None = None
    field: str | None = None


@dataclass(frozen=True)
class Profile:
    """A rig profile: source column name -> canonical `<signal>_<unit>` name; columns to ignore."""

    name: str
    columns: dict[str, str]
    ignore: frozenset[str]

    @classmethod
    def load(cls, path: Path) -> Profile:
        return cls.parse(path.read_bytes(), path.name)

    @classmethod
    def parse(cls, data: bytes, filename: str = "profile") -> Profile:
        text = data.decode("utf-8", errors="replace")
        try:
            raw = json.loads(text) if filename.endswith(".json") or text.lstrip().startswith("{") else tomllib.loads(text)
        except (ValueError, tomllib.TOMLDecodeError, RecursionError) as exc:
            raise BadUpload(f"rig profile is neither valid TOML nor JSON: {exc}", file=filename) from None
        if not isinstance(raw, dict):
            raise BadUpload(f"rig profile must be a table (name, columns, ignore), not a JSON {type(raw).__name__}",
                            file=filename, field="profile")
        cols = raw.get("columns", {})
        if not isinstance(cols, dict):
            raise BadUpload("rig profile 'columns' must be a table of source name -> canonical name", file=filename)
        mapping: dict[str, str] = {}
        for src, dst in cols.items():
            if isinstance(dst, dict):
                try:
                    dst = f"{dst['signal']}_{dst['unit']}" if dst.get("unit", "1") != "1" else dst["signal"]
                except KeyError as exc:
                    raise BadUpload(f"profile entry needs 'signal' (and 'unit'): missing {exc}", file=filename, column=src) from None
            if not isinstance(dst, (str, int, float)) or isinstance(dst, bool):
                raise BadUpload(f"profile entry must name a column (<signal>_<unit>), not a {type(dst).__name__}",
                                file=filename, column=str(src))
            mapping[str(src)] = str(dst)
        ignore = raw.get("ignore", [])
        if not isinstance(ignore, list) or not all(isinstance(i, (str, int, float)) for i in ignore):
            raise BadUpload("rig profile 'ignore' must be a list of column names", file=filename, field="ignore")
        return cls(name=str(raw.get("name", filename)), columns=mapping, ignore=frozenset(map(str, ignore)))


def resolve(name: str) -> ColumnMap | None:
    """Canonical column name -> ColumnMap, or None if it names no known signal/unit."""
    reg = registry()
    parts = name.split("_")
    for k in (2, 1):
        if len(parts) <= k:
            continue
        unit = "_".join(parts[-k:])
        base = "_".join(parts[:-k])
        if base.lower() in TIME_NAMES and units.known(unit) and units.si_of(unit) == "s":
            return ColumnMap(name, "time", unit, units.factor(unit))
        hit = reg.signals.get(base)
        if hit and units.known(unit):
            spec, f = hit
            if units.si_of(unit) != f.unit:
                return None
            return ColumnMap(name, base, unit, units.factor(unit), spec.topic, f.name)
    hit = reg.signals.get(name)
    if hit and hit[1].unit == "1":
        return ColumnMap(name, name, "1", 1.0, hit[0].topic, hit[1].name)
    return None


def map_columns(names: list[str], *, file: str, profile: Profile | None = None) -> list[ColumnMap]:
    """Map every source column, or raise BadUpload naming the first one that cannot be."""
    out: list[ColumnMap] = []
    seen: dict[str, str] = {}
    for name in names:
        if profile and name in profile.ignore:
            continue
        canonical = profile.columns.get(name, name) if profile else name
        cm = resolve(canonical)
        if cm is None:
            raise BadUpload(
                _why_unknown(canonical)
                + " Columns are named <signal>_<unit> (e.g. slave_q1_mm, line1_psi, needle_force_N, t_s);"
                " map other names with a rig profile.",
                file=file,
                column=name,
            )
        if cm.signal in seen:
            raise BadUpload(f"signal {cm.signal!r} given twice (also by column {seen[cm.signal]!r})", file=file, column=name)
        seen[cm.signal] = name
        out.append(ColumnMap(name, cm.signal, cm.unit, cm.factor, cm.topic, cm.field))
    if "time" not in seen:
        raise BadUpload("no time column: expected one of t_s, t_ms, t_us, t_ns", file=file, column="t_s")
    if len(out) < 2:
        raise BadUpload("no signal columns besides time", file=file)
    return out


def _why_unknown(name: str) -> str:
    reg = registry()
    parts = name.split("_")
    for k in (2, 1):
        if len(parts) <= k:
            continue
        unit, base = "_".join(parts[-k:]), "_".join(parts[:-k])
        if base in reg.signals:
            si = reg.signals[base][1].unit
            if not units.known(unit):
                return f"unknown unit {unit!r} for signal {base!r} (SI unit {si!r})."
            return f"unit {unit!r} is not a {si!r} quantity, as signal {base!r} needs."
    if name in reg.signals:
        return f"signal {name!r} needs a unit suffix, e.g. {name}_{reg.signals[name][1].unit}."
    return f"unknown column {name!r}."
