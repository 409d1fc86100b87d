"""`python -m mrlab.replay [DIR]`: write every kind's dashboard as DIR/<kind>.rbl
(default `dashboards/`) with a manifest of the blueprint version."""

import sys
from pathlib import Path

from mrlab.replay.blueprints import write_dashboards

target = Path(sys.argv[1] if len(sys.argv) > 1 else "dashboards")
for kind, name in write_dashboards(target).items():
    print(f"{kind}: {target / name}")
