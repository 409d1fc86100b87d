"""One Rerun dashboard per experiment kind: functions returning `rrb.Blueprint` values
over the entity layout of `mrlab.replay.entities`. `python -m mrlab.replay DIR`
writes them as `<kind>.rbl` files (the repository keeps them in `dashboards/`).

Bump `BLUEPRINT_VERSION` whenever a layout or an entity path changes: cached `.rrd`
files are keyed by it.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

from mrlab.kinds import KINDS, check_kind
from mrlab.replay import entities as E

BLUEPRINT_VERSION = "4"


class _Views:
    """View builders for the runs under `roots` ('' = a single run at the top level)."""

    def __init__(self, roots: Sequence[str]) -> None:
        self.roots = list(roots)

    def q(self, *rels: str) -> list[str]:
        return [E.path(r, rel) + "/**" for r in self.roots for rel in rels]

    def ts(self, name: str, *rels: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(name=name, origin="/", contents=self.q(*rels), plot_legend=rrb.Corner2D.LeftTop)

    def position(self, axis: str) -> rrb.TimeSeriesView:
        return self.ts(f"{axis}: master and slave [mm]", f"position/{axis}")

    def pressure(self) -> rrb.TimeSeriesView:
        return self.ts("line pressures [kPa]", "pressure")

    def errors(self) -> rrb.TimeSeriesView:
        return self.ts("transmission error slave - master [mm]", E.TRANSMISSION_ERROR)

    def xy(self, pair: str) -> rrb.Container | rrb.View:
        ref, resp, _ = E.XY_PAIRS[pair]
        views = [rrb.Spatial2DView(name=f"{r + ': ' if r else ''}{resp} vs {ref}", origin=E.xy(r, pair),
                                   contents=[E.xy(r, pair) + "/**"]) for r in self.roots]
        return views[0] if len(views) == 1 else rrb.Horizontal(*views)

    def robot(self) -> rrb.Spatial3DView:
        return rrb.Spatial3DView(
            name="robot (forward kinematics)", origin="/", contents=self.q(E.ROBOT),
            eye_controls=rrb.EyeControls3D(position=(0.24, -0.3, 0.3), look_target=(0.03, 0.0, 0.2), eye_up=(0.0, 0.0, 1.0)),
        )

    def states(self) -> rrb.StateTimelineView:
        return rrb.StateTimelineView(name="verdict windows and controller state", origin="/",
                                     contents=self.q(E.VERDICT_WINDOWS, E.CONTROLLER))

    def logs(self) -> rrb.Tabs:
        return rrb.Tabs(
            self.states(),
            rrb.TextLogView(name="verdicts", origin="/", contents=self.q(E.VERDICT_LOG)),
            rrb.TextLogView(name="events", origin="/", contents=self.q(E.EVENTS)),
            rrb.TextDocumentView(name="replay notes", origin="/", contents=[E.path(r, E.NOTES) for r in self.roots]),
        )

    def scanner(self) -> rrb.Container | rrb.View:
        views = [rrb.Spatial2DView(name=f"{r + ': ' if r else ''}MR image and SNR ROIs", origin=E.path(r, E.SCANNER),
                                   contents=[E.path(r, E.SCANNER, "image"), E.path(r, E.SCANNER, "rois")]) for r in self.roots]
        return views[0] if len(views) == 1 else rrb.Horizontal(*views)


def _two_columns(left: Sequence, right: Sequence, shares=(3, 2)) -> rrb.Horizontal:
    return rrb.Horizontal(rrb.Vertical(*left), rrb.Vertical(*right), column_shares=list(shares))


def _angulation(v: _Views) -> rrb.Container:
    """Master and slave per axis, pressures and errors; the needle angle (IMU and FK), its
    error, the insertion and the forces one tab away; XY fits, the robot and the logs."""
    return _two_columns(
        [v.position("q1"), v.position("q2"),
         rrb.Tabs(v.pressure(), v.errors(), v.position("z")),
         rrb.Tabs(v.ts("needle angles: IMU and FK [deg]", E.NEEDLE_ANGLE, E.NEEDLE_ANGLE_FK),
                  v.ts("angle error IMU - FK [deg]", E.ANGLE_ERROR),
                  v.ts("needle and master force [N]", E.NEEDLE_FORCE, E.MASTER_FORCE))],
        [rrb.Horizontal(v.xy("q1"), v.xy("q2")), v.robot(), v.logs()],
    )


def _insertion_steps(v: _Views) -> rrb.Container:
    return _two_columns([v.position("z"), v.pressure(), v.errors()], [v.xy("z"), v.robot(), v.logs()])


def _insertion_force(v: _Views) -> rrb.Container:
    return _two_columns(
        [v.position("z"), v.ts("needle and master force [N]", E.NEEDLE_FORCE, E.MASTER_FORCE), v.pressure()],
        [rrb.Horizontal(v.xy("force"), v.xy("z")), v.robot(), v.logs()],
    )


def _penetration(v: _Views) -> rrb.Container:
    return _two_columns(
        [v.position("z"), v.ts("needle force [N]", E.NEEDLE_FORCE, E.MASTER_FORCE),
         v.ts("needle deflection [mm]", E.NEEDLE_DEFLECTION), v.pressure()],
        [v.robot(), v.xy("z"), v.logs()],
    )


def _virtual_fixture(v: _Views) -> rrb.Container:
    return _two_columns(
        [v.position("q1"), v.position("q2"), v.pressure(), v.states()],
        [rrb.Horizontal(v.xy("q1"), v.xy("q2")), v.robot(), v.logs()],
    )


def _angle_compensation(v: _Views) -> rrb.Container:
    return _two_columns(
        [v.ts("needle angles: IMU and FK [deg]", E.NEEDLE_ANGLE, E.NEEDLE_ANGLE_FK),
         v.ts("angle error IMU - FK [deg]", E.ANGLE_ERROR), v.position("q1"), v.position("q2"), v.states()],
        [v.robot(), v.errors(), v.logs()],
    )


def _mr_scan(v: _Views) -> rrb.Container:
    """The image with its ROIs, and beside it the scan's results (SNR per image and pair,
    geometry, ACR, notes), the SNR per summary, the summaries and verdicts."""
    results = [rrb.TextDocumentView(name=f"{r + ': ' if r else ''}scan results", origin=E.path(r, E.SCANNER, "results"),
                                    contents=[E.path(r, E.SCANNER, "results")]) for r in v.roots]
    return rrb.Horizontal(
        v.scanner(),
        rrb.Vertical(*results,
                     rrb.Tabs(v.ts("SNR", f"{E.SCANNER}/snr"),
                              rrb.TextLogView(name="scan summaries", origin="/", contents=v.q(f"{E.SCANNER}/summary"))),
                     v.logs(), row_shares=[3] * len(results) + [1, 2]),
        column_shares=[3, 2],
    )


def _workspace(v: _Views) -> rrb.Container:
    return _two_columns(
        [v.robot()],
        [v.ts("needle angles: IMU and FK [deg]", E.NEEDLE_ANGLE, E.NEEDLE_ANGLE_FK), v.position("q1"), v.position("q2"), v.logs()],
        shares=(3, 2),
    )


def _free(v: _Views) -> rrb.Container:
    return _two_columns([v.position("q1"), v.position("q2"), v.position("z"), v.pressure()], [v.robot(), v.logs()])


LAYOUTS: dict[str, Callable[[_Views], rrb.Container]] = {
    "staircase": _angulation,
    "trapezoid": _angulation,
    "chirp": _angulation,
    "insertion_steps": _insertion_steps,
    "insertion_force": _insertion_force,
    "penetration": _penetration,
    "virtual_fixture": _virtual_fixture,
    "angle_compensation": _angle_compensation,
    "mr_scan": _mr_scan,
    "workspace_poses": _workspace,
    "free": _free,
}
assert set(LAYOUTS) == set(KINDS), "every experiment kind needs a dashboard"


def blueprint_for(kind: str, *, roots: Sequence[str] = ("",)) -> rrb.Blueprint:
    """The dashboard of an experiment kind; `roots` are the run labels of a comparison
    recording (their series overlay in each plot), '' for one run."""
    check_kind(kind)
    if not roots:
        raise ValueError("roots must name at least one run root ('' for a single run)")
    return rrb.Blueprint(
        LAYOUTS[kind](_Views(roots)),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="expanded"),
    )


def blueprint_rbl(kind: str, out_path) -> Path:
    """Save the dashboard of `kind` as an .rbl blueprint file (opens with `rerun FILE`)."""
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    blueprint_for(kind).save(E.APPLICATION_ID, out)
    return out


def write_dashboards(out_dir) -> dict[str, str]:
    """Every kind's `.rbl` in `out_dir`, plus `manifest.json` (version, kind -> file)."""
    out = Path(out_dir)
    files = {kind: blueprint_rbl(kind, out / f"{kind}.rbl").name for kind in LAYOUTS}
    manifest = {"blueprint_version": BLUEPRINT_VERSION, "rerun_sdk": rr.__version__,
                "application_id": E.APPLICATION_ID, "kinds": files}
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return files

