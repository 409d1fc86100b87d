"""Foxglove layouts per kind: the committed files are current, every plotted path names a
registry topic and field, and the 3D panel shows the robot topics of the Foxglove view."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mrlab.kinds import KINDS
from mrlab.replay.foxglove_layout import layout_for
from mrlab.schemas import registry

DASHBOARDS = Path(__file__).resolve().parents[2] / "dashboards"


@pytest.mark.parametrize("kind", list(KINDS))
def test_layout_file_is_current_and_names_real_fields(kind: str) -> None:
    layout = layout_for(kind)
    assert json.loads((DASHBOARDS / f"{kind}.foxglove.json").read_text()) == layout, "run python -m mrlab.replay"
    reg = registry()
    panels = layout["configById"]
    plots = [p for k, p in panels.items() if k.startswith("Plot!")]
    assert plots
    for p in plots:
        for path in p["paths"]:
            topic, field = path["value"].rsplit(".", 1)
            assert field in {f.name for f in reg.topics[topic].fields}, path
    assert panels["3D!robot"]["topics"] == {"/robot/scene": {"visible": True}}
    assert reg.topics["/robot/scene"].message == "foxglove.SceneUpdate" and reg.topics["/tf"].message == "foxglove.FrameTransforms"

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(layout["layout"])) == sorted(panels)  # every panel placed once
