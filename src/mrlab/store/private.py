"""The data folder is private to the service's user: folders 0700, files 0700 & ~0111
(0600), whatever umask the process was started with. `make_private(data_dir)` fixes what
exists (a folder from before, a file another tool wrote) and sets the process umask to
0077 so every file created afterwards (catalog and its journal, runs, uploads and DICOM,
reports, caches, keys) is born private, by SQLite and third-party writers too."""

from __future__ import annotations

import os
import stat
from pathlib import Path

DIR_MODE = 0o700
FILE_MODE = 0o600
UMASK = 0o077


def make_private(root: Path) -> int:
    """Create `root` (0700) if needed, set the process umask to 0077 and tighten every
    folder and regular file below it; returns how many modes were changed."""
    os.umask(UMASK)
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    changed = 0
    for dirpath, _dirnames, filenames in os.walk(root):
        for name, mode in [(dirpath, DIR_MODE)] + [(os.path.join(dirpath, f), FILE_MODE) for f in filenames]:
            try:
                st = os.lstat(name)
            except FileNotFoundError:  # removed meanwhile (a tmp file)
                continue
            if stat.S_ISLNK(st.st_mode) or not (stat.S_ISDIR(st.st_mode) or stat.S_ISREG(st.st_mode)):
                continue
            want = mode if stat.S_ISDIR(st.st_mode) else (stat.S_IMODE(st.st_mode) & 0o700) | FILE_MODE
            if stat.S_IMODE(st.st_mode) != want:
                os.chmod(name, want)
                changed += 1
    return changed
