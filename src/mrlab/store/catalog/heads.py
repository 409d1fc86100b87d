"""The heads of the catalog's migration files, read without importing alembic or
SQLAlchemy (a CLI command's start pays neither when the catalog is already at head)."""

from __future__ import annotations

import re
from pathlib import Path

MIGRATIONS = Path(__file__).resolve().parents[1] / "migrations"
_REV = re.compile(r"^(down_revision|revision)\s*=\s*['\"]?([^'\"\s]+)['\"]?\s*$", re.M)


def head_revisions() -> set[str]:
    """The migration heads, read from the version files' `revision`/`down_revision` lines
    (what alembic computes, without importing it: ~0.5 s of a CLI command's start)."""
    revs, downs = set(), set()
    for f in (MIGRATIONS / "versions").glob("*.py"):
        found = dict(_REV.findall(f.read_text()))
        if "revision" not in found:
            return set()  # a layout this parser does not know: let alembic decide
        revs.add(found["revision"])
        if found.get("down_revision", "None") != "None":
            downs.add(found["down_revision"])
    return revs - downs
