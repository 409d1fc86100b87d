"""`python -m mrlab.replay [DIR]`: write every kind's dashboard as DIR/<kind>.rbl
(default `dashboards/`) with a manifest of the blueprint version, and its Foxglove layout
as DIR/<kind>.foxglove.json."""

import sys
from pathlib import Path

from mrlab.replay.blueprints import write_dashboards
from mrlab.replay.foxglove_layout import write_layouts

target = Path(sys.argv[1] if len(sys.argv) > 1 else "dashboards")
for kind, name in write_dashboards(target).items():
    print(f"{kind}: {target / name}")
for path in write_layouts(target):
    print(f"foxglove layout: {path}")
