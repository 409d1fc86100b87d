"""The published figures a reproduction compares with: read from the [agreement] table of
the simulator's parameter file (band, lengths, note; src/mrlab/sim/parameters.toml), the
paper's value from the spec rule unless the file states it, and the role (calibration
target or prediction) from the same file's parameter sources."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

from mrlab.sim.parameters import PARAMETERS_FILE, agreement_table, parameter_info
from mrlab.validate.spec import Spec

FIGURES_FILE = PARAMETERS_FILE  # the agreement bands live beside the parameters they judge
_CITED = re.compile(r"(?:calibrated \(|paper )([AGNCMK]\d+)")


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


def calibration_ids(path: Path = FIGURES_FILE) -> dict[str, list[str]]:
    """SPECS ID -> the parameters whose source cites it ("calibrated (<ID>", "paper <ID>")."""
    out: dict[str, list[str]] = {}
    for name, info in parameter_info(path).items():
        for sid in _CITED.findall(info.source):
            out.setdefault(sid, []).append(name)
    return out


def held_out(path: Path = FIGURES_FILE) -> tuple[str, ...]:
    return tuple(agreement_table(path).get("held_out", ()))


def load_figures(spec: Spec, path: Path = FIGURES_FILE) -> list[Figure]:
    """Every figure of the file against `spec` (its rules give the paper's value and unit);
    ValueError naming the entry when one is malformed or names no verdict of the spec."""
    doc = agreement_table(path)
    cited = calibration_ids(path)
    out: list[Figure] = []
    for check_id, e in doc.get("figures", {}).items():
        group, _, verdict = check_id.partition(".")
        g = spec.groups.get(group)
        rule = g.rules.get(verdict) if g is not None else None
        if rule is None:
            raise ValueError(f"{path.name}: [agreement] figure {check_id!r} is no verdict of spec {spec.version}")
        paper = e.get("paper", rule.nominal if math.isfinite(rule.nominal) else None)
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
                          sid in cited, rule.unit))
    return out
