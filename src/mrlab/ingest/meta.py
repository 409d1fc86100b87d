"""Run metadata given with an upload (multipart fields or CLI flags), validated at the edge."""

from __future__ import annotations

from datetime import datetime, timezone

from pydantic import BaseModel, Field, field_validator, model_validator

from mrlab.kinds import KINDS
from mrlab.units import FT_M


class RunMeta(BaseModel):
    """What a rig says about a log. Lengths in SI; `tubing_length_ft` is accepted too."""

    rig: str = Field(min_length=1, max_length=128, description="Rig or scanner name.")
    kind: str | None = Field(default=None, description=f"Experiment kind: {', '.join(KINDS)}; detected when absent.")
    tubing_length_m: float | None = Field(default=None, gt=0, lt=100, description="Water line length, m.")
    tubing_length_ft: float | None = Field(default=None, gt=0, lt=330, description="Water line length, ft (converted to m).")
    fluid: str | None = Field(default=None, max_length=64)
    operator: str | None = Field(default=None, max_length=128)
    notes: str | None = Field(default=None, max_length=10000)
    tags: list[str] = Field(default_factory=list, description="Tags, e.g. ['nightly', 'rig-a'].")
    clock_epoch_ns: int | None = Field(default=None, description="Unix ns of the log's t = 0.")
    configuration: str | None = Field(default=None, description="Scanner runs: baseline, bedside, in_bore, actuating.")
    baseline_run: str | None = Field(default=None, description="Run id of the baseline (C1 penetration, M2/M3 scans).")
    angle_feedback_on_s: float | None = Field(default=None, ge=0, lt=1e7, description=(
        "Run time (s) the angle feedback (C3) was switched on, when the log has no ctrl_angle_feedback column."))

    @field_validator("kind")
    @classmethod
    def _kind(cls, v: str | None) -> str | None:
        if v is not None and v not in KINDS:
            raise ValueError(f"unknown experiment kind {v!r}; known: {', '.join(KINDS)}")
        return v

    @field_validator("tags", mode="before")
    @classmethod
    def _tags(cls, v):
        if isinstance(v, str):
            v = v.split(",")
        return [t.strip() for t in v if t and t.strip()]

    @field_validator("clock_epoch_ns", mode="before")
    @classmethod
    def _epoch(cls, v):
        """Accept Unix ns (int), Unix s (float or small int) or an ISO 8601 time."""
        if v is None or v == "":
            return None
        if isinstance(v, str):
            try:
                v = float(v) if "." in v or "e" in v.lower() else int(v)
            except ValueError:
                dt = datetime.fromisoformat(v.replace("Z", "+00:00"))
                if dt.tzinfo is None:
                    dt = dt.replace(tzinfo=timezone.utc)
                return int(dt.timestamp() * 1e9)
        if isinstance(v, float) or abs(int(v)) < 10**12:
            return int(round(float(v) * 1e9))
        return int(v)

    @model_validator(mode="after")
    def _tubing(self) -> "RunMeta":
        if self.tubing_length_ft is not None:
            m = self.tubing_length_ft * FT_M
            if self.tubing_length_m is not None and abs(self.tubing_length_m - m) > 1e-3:
                raise ValueError("tubing_length_m and tubing_length_ft disagree")
            self.tubing_length_m = m
        return self

    def as_metadata(self) -> dict[str, str]:
        """String map for the MCAP metadata record `mrlab.run`."""
        out: dict[str, str] = {"rig": self.rig}
        for key in ("kind", "fluid", "operator", "notes", "configuration", "baseline_run"):
            val = getattr(self, key)
            if val:
                out[key] = str(val)
        if self.tubing_length_m is not None:
            out["tubing_length_m"] = repr(self.tubing_length_m)
        if self.angle_feedback_on_s is not None:
            out["angle_feedback_on_s"] = repr(self.angle_feedback_on_s)
        if self.tags:
            out["tags"] = ",".join(self.tags)
        if self.clock_epoch_ns is not None:
            out["clock_epoch_ns"] = str(self.clock_epoch_ns)
        return out
