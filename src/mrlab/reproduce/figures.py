"""The published figures a reproduction compares with: read from the [agreement] table of
the simulator's parameter file (band, lengths, note; src/mrlab/sim/parameters.toml), the
paper's value from the spec rule unless the file states it, and the role (calibration
target or prediction) from the sources of the file's parameters and of the protocols'
declared inputs (`mrlab.protocols.inputs`).

A source cites a SPECS ID ("calibrated (C4 ...", "paper A6"): every figure of that ID is
then a calibration target, unless the same source names figures of that ID by their
check_id ("angle_compensation.theta_rms_open"): then only those are."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

from mrlab.protocols.inputs import INPUTS
from mrlab.sim.parameters import PARAMETERS_FILE, agreement_table, parameter_info
from mrlab.validate.spec import Spec

FIGURES_FILE = PARAMETERS_FILE  # the agreement bands live beside the parameters they judge
_CITED = re.compile(r"(?:calibrated \(|paper )([AGNCMK]\d+)")
_CHECK_ID = re.compile(r"\b[a-z_]+\.[a-z_]+\b")


@dataclass(frozen=True)
class Figure:
    """One published figure: the verdict that measures it, its SPECS ID, the paper's value
    and the two-sided agreement band [lo, hi] (SI), the line lengths it was published for."""

    check_id: str
    spec_id: str
    paper: float | None
    lo: float | None
    hi: float | None
    lengths_ft: tuple[float, ...]
    note: str
    calibrated: bool
    unit: str
    verdict: str = ""  # the spec verdict measuring it: check_id unless the figure is one of its details
    detail: str = ""  # the verdict's details key holding the figure ("" = the verdict's value)

    @property
    def role(self) -> str:
        return "calibration" if self.calibrated else "prediction"

    def agreement(self, median: float, p5: float, p95: float) -> str:
        """inside (the median is in the band), overlaps (the 5-95 % range meets it), outside."""
        if self.lo is None or self.hi is None or not math.isfinite(median):
            return "no band"
        if self.lo <= median <= self.hi:
            return "inside"
        if p95 >= self.lo and p5 <= self.hi:
            return "overlaps"
        return "outside"


def _sources(path: Path) -> dict[str, str]:
    out = {name: info.source for name, info in parameter_info(path).items()}
    out.update({f"{proto}.{k}": v.source for proto, ins in INPUTS.items() for k, v in ins.items()})
    return out


def _figure_ids(path: Path) -> dict[str, str]:
    return {cid: str(e.get("id", "")) for cid, e in agreement_table(path).get("figures", {}).items()}


def calibration_ids(path: Path = FIGURES_FILE) -> dict[str, list[str]]:
    """SPECS ID -> the parameters and protocol inputs whose source cites it
    ("calibrated (<ID>", "paper <ID>")."""
    out: dict[str, list[str]] = {}
    for name, src in _sources(path).items():
        for sid in _CITED.findall(src):
            out.setdefault(sid, []).append(name)
    return out


def calibrated_figures(path: Path = FIGURES_FILE) -> dict[str, list[str]]:
    """check_id -> the parameters and protocol inputs calibrated on that figure (module
    docstring: an ID's every figure, or only the figures the citing source names)."""
    ids = _figure_ids(path)
    out: dict[str, list[str]] = {}
    for name, src in _sources(path).items():
        named = {c for c in _CHECK_ID.findall(src) if c in ids}
        for sid in set(_CITED.findall(src)):
            scoped = {c for c in named if ids[c] == sid}
            for cid in scoped or {c for c, i in ids.items() if i == sid}:
                out.setdefault(cid, []).append(name)
    return out


def held_out_leaks(path: Path = FIGURES_FILE) -> dict[str, list[str]]:
    """Held-out figures (`held_out` lists SPECS IDs and figure check_ids) some parameter or
    protocol input is calibrated on: check_id -> citing names; {} when none."""
    held = set(held_out(path))
    ids = _figure_ids(path)
    return {cid: names for cid, names in calibrated_figures(path).items() if cid in held or ids.get(cid) in held}


def held_out(path: Path = FIGURES_FILE) -> tuple[str, ...]:
    return tuple(agreement_table(path).get("held_out", ()))


def load_figures(spec: Spec, path: Path = FIGURES_FILE) -> list[Figure]:
    """Every figure of the file against `spec` (its rules give the paper's value and unit);
    ValueError naming the entry when one is malformed or names no verdict of the spec."""
    doc = agreement_table(path)
    cited = calibrated_figures(path)
    out: list[Figure] = []
    for check_id, e in doc.get("figures", {}).items():
        measured_by = str(e.get("verdict", check_id))
        detail = str(e.get("detail", ""))
        group, _, verdict = measured_by.partition(".")
        g = spec.groups.get(group)
        rule = g.rules.get(verdict) if g is not None else None
        if rule is None:
            raise ValueError(f"{path.name}: [agreement] figure {check_id!r} is no verdict of spec {spec.version}")
        if detail and ("paper" not in e or "unit" not in e):
            raise ValueError(f"{path.name}: [agreement] figure {check_id!r}: a verdict's detail needs its paper and unit")
        paper = e.get("paper", None if detail else rule.nominal if math.isfinite(rule.nominal) else None)
        lo: float | None = None
        hi: float | None = None
        if "band" in e:
            lo, hi = (float(v) for v in e["band"])
        elif "band_rel" in e and paper is not None:
            f = float(e["band_rel"])
            lo, hi = sorted((paper * (1 - f), paper * (1 + f)))
        if lo is not None and hi is not None and not lo <= hi:
            raise ValueError(f"{path.name}: [agreement] figure {check_id!r}: band lo > hi")
        sid = str(e["id"])
        out.append(Figure(check_id, sid, None if paper is None else float(paper), lo, hi,
                          tuple(float(x) for x in e.get("lengths_ft", ())), str(e.get("note", "")),
                          check_id in cited, str(e.get("unit", rule.unit)), measured_by, detail))
    return out
