"""A DICOM series sent as several files (multipart `file` parts, or a folder given to the
CLI) becomes one stored zip, so the run keeps a single upload that re-analyses the same.

The zip is deterministic: members sorted by name then content, uncompressed, fixed
timestamps; the same files in any order give the same bytes, hence the same run id.
Duplicates are kept (the analysis warns about them by name)."""

from __future__ import annotations

import hashlib
import zipfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from mrlab.errors import BadUpload

_HEAD = 132
_EPOCH = (1980, 1, 1, 0, 0, 0)  # the earliest zip timestamp: members carry no upload time
_SKIP = ("__MACOSX", ".DS_Store", "Thumbs.db")


@dataclass(frozen=True)
class Bundle:
    path: Path
    filename: str
    sha256: str
    size_bytes: int
    members: tuple[str, ...]
    skipped: tuple[str, ...] = ()  # folder files left out (not DICOM), by relative name


def _kind(path: Path) -> str:
    """'dicom', 'zip' or 'other' from the first bytes (DICM magic at 128, zip signature)."""
    with open(path, "rb") as fh:
        head = fh.read(_HEAD)
    if len(head) >= _HEAD and head[128:132] == b"DICM":
        return "dicom"
    if head[:4] == b"PK\x03\x04":
        return "zip"
    return "other"


def bundle_parts(parts: Sequence[tuple[str, Path]], out: Path) -> Bundle:
    """Several uploaded files (name, temp path) of one series -> one zip at `out`.

    Every part must be a DICOM file (by content): a CSV or a zip among them is refused,
    naming it, since several parts only ever make one image series."""
    if len(parts) < 2:
        raise ValueError(f"bundle_parts needs at least two parts, got {len(parts)}")
    for name, path in parts:
        kind = _kind(path)
        if kind == "zip":
            raise BadUpload("a zip among several 'file' parts: send the zip alone, or the DICOM files as parts",
                            file=name, field="file")
        if kind != "dicom":
            raise BadUpload("several 'file' parts make one DICOM series, and this part is not DICOM "
                            "(no 'DICM' magic at byte 128)", file=name, field="file")
    return _write(((PurePosixPath(n).name or "part", p) for n, p in parts), out, _label(parts))


def bundle_folder(folder: Path, out: Path) -> Bundle:
    """Every DICOM file under `folder` (recursive, hidden files skipped) -> one zip at `out`.

    Files that are not DICOM (a README, a scanner's XML) are left out and listed in
    `skipped`; a folder with no DICOM file is refused."""
    folder = Path(folder)
    files = sorted(p for p in folder.rglob("*") if p.is_file()
                   and not any(part.startswith(".") or part in _SKIP for part in p.relative_to(folder).parts))
    keep: list[tuple[str, Path]] = []
    skipped: list[tuple[str, Path]] = []
    for p in files:
        rel = p.relative_to(folder).as_posix()
        (keep if _kind(p) == "dicom" else skipped).append((rel, p))
    if not keep:
        raise BadUpload("no DICOM file (with the 'DICM' magic at byte 128) in the folder"
                        + (f"; found {', '.join(r for r, _ in skipped[:5])}" if skipped else ""), file=str(folder))
    b = _write(keep, out, f"{folder.resolve().name or 'folder'}.zip")
    return Bundle(b.path, b.filename, b.sha256, b.size_bytes, b.members, tuple(r for r, _ in skipped))


def _label(parts: Sequence[tuple[str, Path]]) -> str:
    first = PurePosixPath(parts[0][0]).name
    return f"{first} and {len(parts) - 1} more.zip"


def _write(items: Iterable[tuple[str, Path]], out: Path, filename: str) -> Bundle:
    entries = []
    for name, path in items:
        h = hashlib.sha256()
        with open(path, "rb") as fh:
            while chunk := fh.read(1 << 20):
                h.update(chunk)
        entries.append((name, h.hexdigest(), path))
    entries.sort(key=lambda e: (e[0], e[1]))
    used: dict[str, int] = {}
    names = []
    for name, _, _ in entries:  # the same name twice (two folders, two parts): name~2
        k = used.get(name, 0) + 1
        used[name] = k
        stem, dot, ext = name.rpartition(".") if "." in PurePosixPath(name).name else (name, "", "")
        names.append(name if k == 1 else f"{stem}~{k}{dot}{ext}")
    try:
        with zipfile.ZipFile(out, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as z:
            for member, (_, _, path) in zip(names, entries):
                info = zipfile.ZipInfo(member, date_time=_EPOCH)
                info.compress_type = zipfile.ZIP_STORED
                info.external_attr = 0o644 << 16
                with open(path, "rb") as src, z.open(info, "w", force_zip64=True) as dst:
                    while chunk := src.read(1 << 20):
                        dst.write(chunk)
        h = hashlib.sha256()
        with open(out, "rb") as fh:
            while chunk := fh.read(1 << 20):
                h.update(chunk)
    except BaseException:
        Path(out).unlink(missing_ok=True)
        raise
    return Bundle(Path(out), filename, h.hexdigest(), Path(out).stat().st_size, tuple(names))
