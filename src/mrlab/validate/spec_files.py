"""Where the spec files are and which versions exist (stdlib only): what a cached verdict
needs to find its spec file and digest without parsing the spec and its check modules."""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

VERSION_RE = re.compile(r"^v(\d+)$")


def specs_dir() -> Path:
    """The repository's `specs/` folder (or `MRLAB_SPECS_DIR`)."""
    return Path(os.environ.get("MRLAB_SPECS_DIR", Path(__file__).resolve().parents[3] / "specs"))


def spec_versions(directory: Path | None = None) -> list[str]:
    """Versions present in the specs folder, oldest first (v1, v2, ..., v10)."""
    d = directory or specs_dir()
    found = [p.stem for p in d.glob("v*.toml") if VERSION_RE.match(p.stem)]
    return sorted(found, key=lambda v: int(v[1:]))


def file_digest(path: Path | str) -> str:
    """SHA-256 of a spec file's text: a verdict is cached per (run, exact spec)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
