"""One bound for the local caches (run and upload copies of an S3 store, `.rrd` and other
exports under `cache/`): least recently used files go first. Only plain files directly in
the cached folders count (live sessions write to subfolders of runs/: never evicted),
and files under `cache/` at any depth (lock files, dot-names, are kept)."""

from __future__ import annotations

import os
import time
from pathlib import Path

CACHE_MAX_BYTES = 20 * 1024**3  # default bound (Settings.cache_max_bytes)


def touch(path: Path) -> None:
    """Mark `path` used now (its access time; the modification time is kept: a cached
    copy of a mutable object carries the object's version in it)."""
    try:
        os.utime(path, (time.time(), path.stat().st_mtime))
    except FileNotFoundError:
        pass


def cached_files(dirs: list[Path]) -> list[tuple[Path, os.stat_result]]:
    """(path, stat) of every evictable file in `dirs` (the `cache` folder recursively)."""
    out = []
    for d in dirs:
        if not d.is_dir():
            continue
        found = d.rglob("*") if d.name == "cache" else d.iterdir()
        for p in found:
            if p.name.startswith("."):
                continue
            try:
                st = p.stat()
            except FileNotFoundError:  # evicted or replaced by another thread
                continue
            if p.is_file():
                out.append((p, st))
    return out


def trim(dirs: list[Path], max_bytes: int, *, keep: Path | None = None) -> list[Path]:
    """Delete least recently used files of `dirs` until they hold at most `max_bytes`
    (never `keep`, the file being handed out); the evicted paths."""
    files = cached_files(dirs)
    total = sum(st.st_size for _, st in files)
    evicted: list[Path] = []
    for p, st in sorted(files, key=lambda f: max(f[1].st_atime, f[1].st_mtime)):
        if total <= max_bytes:
            break
        if keep is not None and p == keep:
            continue
        p.unlink(missing_ok=True)
        total -= st.st_size
        evicted.append(p)
    return evicted


def files_of_run(cache_root: Path, run_id: str) -> list[Path]:
    """Every derived file of one run under `cache_root` (cache/): the exports name a run's
    files `<run_id>.*` (`.rrd`, Foxglove views) with a `.<run_id>.lock`, and a comparison
    `cmp.<a>-vs-<b>.*` (with `.cmp.<a>-vs-<b>.lock`), which belongs to each run it shows."""
    root = Path(cache_root)
    if not root.is_dir():
        return []
    out = []
    for p in root.rglob("*"):
        name = p.name.removeprefix(".")
        if name.startswith("cmp."):
            mine = run_id in name[4:].split(".", 1)[0].split("-vs-")
        else:
            mine = name.split(".", 1)[0] == run_id
        if mine and p.is_file():
            out.append(p)
    return sorted(out)
