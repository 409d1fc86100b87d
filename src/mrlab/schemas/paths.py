"""Where the schema sources live: the repository's `schemas/` folder is the one source."""

from __future__ import annotations

import os
from pathlib import Path

SCHEMAS_DIR = Path(os.environ.get("MRLAB_SCHEMAS_DIR", Path(__file__).resolve().parents[3] / "schemas"))
COMPILED = SCHEMAS_DIR / "mrlab.binpb"
TOPICS = SCHEMAS_DIR / "topics.toml"
