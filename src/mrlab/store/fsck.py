"""Consistency of the catalog and the data folder (`mrlab fsck`): files without rows,
rows without files, size/checksum/summary mismatches, quarantined files; and, on
request, re-cataloguing valid run files the catalog lacks or removing unnamed files."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from mrlab.errors import MrlabError
from mrlab.ingest.pipeline import run_id_for
from mrlab.store.catalog.runs import catalog_run, has_run, run_files
from mrlab.store.catalog.uploads import add_upload, upload_by_sha, upload_files
from mrlab.store.files import LocalStore, fsync_dir, sha256_file
from mrlab.store.mcap.reader import read_summary
from mrlab.store.mcap.recover import check as check_mcap
from mrlab.store.runfile import verdicts_sidecar
from mrlab.store.sweep import in_use, unnamed_files


@dataclass
class FsckReport:
    """Findings (keys relative to the data folder) and what was repaired."""

    unnamed: list[str] = field(default_factory=list)  # files no catalog row names
    in_use: list[str] = field(default_factory=list)  # unnamed, but a live ingest holds them
    quarantined: list[str] = field(default_factory=list)
    missing: list[dict] = field(default_factory=list)  # rows whose file is gone
    mismatched: list[dict] = field(default_factory=list)  # size, checksum or summary differs
    recatalogued: list[dict] = field(default_factory=list)
    removed: list[str] = field(default_factory=list)
    refused: list[dict] = field(default_factory=list)  # files --recatalogue could not take

    @property
    def clean(self) -> bool:
        """Nothing left to report (repairs done count as fixed)."""
        return not (self.unnamed or self.quarantined or self.missing or self.mismatched)

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__} | {"clean": self.clean}


def check(catalog, store: LocalStore, *, hashes: bool = True) -> FsckReport:
    """Compare every catalog row with its file and every stored file with the catalog."""
    rep = FsckReport()
    for key in unnamed_files(catalog, store):
        (rep.in_use if in_use(store, key) else rep.unnamed).append(key)
    rep.quarantined = store.quarantined()
    with catalog.session() as s:
        runs, uploads = run_files(s), upload_files(s)
    for rid, key, size, start_ns, count in runs:
        rep_row(rep, store, "run", rid, key, size)
        path = store.data_dir / key
        if path.is_file() and path.stat().st_size == size:
            _check_summary(rep, rid, key, path, start_ns, count)
    for uid, key, size, sha in uploads:
        path = store.data_dir / key
        if rep_row(rep, store, "upload", uid, key, size) and hashes and sha256_file(path) != sha:
            rep.mismatched.append({"row": uid, "file": key, "what": "sha256", "catalog": sha, "file_value": sha256_file(path)})
    return rep


def rep_row(rep: FsckReport, store: LocalStore, kind: str, row_id: str, key: str, size: int) -> bool:
    """Record a missing file or a size mismatch; True if the file is there with its size."""
    path = store.data_dir / key
    if not path.is_file():
        rep.missing.append({"row": row_id, "kind": kind, "file": key})
        return False
    actual = path.stat().st_size
    if actual != size:
        rep.mismatched.append({"row": row_id, "file": key, "what": "bytes", "catalog": size, "file_value": actual})
        return False
    return True


def _check_summary(rep: FsckReport, rid: str, key: str, path: Path, start_ns, count) -> None:
    try:
        summ = read_summary(path)
    except MrlabError as exc:
        rep.mismatched.append({"row": rid, "file": key, "what": "summary", "catalog": "readable", "file_value": str(exc)})
        return
    if summ.start_ns != start_ns or summ.message_count != count:
        rep.mismatched.append({"row": rid, "file": key, "what": "start_ns/message_count",
                               "catalog": [start_ns, count], "file_value": [summ.start_ns, summ.message_count]})


def recatalogue(catalog, store: LocalStore, rep: FsckReport) -> None:
    """Catalogue each valid run file (unnamed or quarantined) the catalog lacks, from its
    own `mrlab.run` metadata, with its upload when that file is there too."""
    candidates = [k for k in rep.unnamed + rep.quarantined
                  if k.endswith(".mcap") and not k.endswith(".verdicts.mcap") and "/runs/" in f"/{k}"]
    for key in candidates:
        src = store.data_dir / key
        rid = src.name[: -len(".mcap")]
        final = store.run_path(rid)
        with catalog.session() as s:
            if has_run(s, rid):
                rep.refused.append({"file": key, "why": f"run {rid} is already catalogued with another file"})
                continue
        try:
            check_mcap(src, require_summary=True)
            meta = read_summary(src).metadata_dict
        except MrlabError as exc:
            rep.refused.append({"file": key, "why": f"not a valid run file: {exc}"})
            continue
        if src != final:
            if final.exists():
                rep.refused.append({"file": key, "why": f"{store.key_of(final)} holds another file"})
                continue
            os.link(src, final)
            fsync_dir(final.parent)
        upload_id, source = None, "simulation" if meta.get("simulated") == "true" else "upload"
        sha = meta.get("upload_sha256")
        ups = [k for k in rep.unnamed + rep.quarantined if sha and Path(k).name.startswith(sha)]
        if "session_id" in meta:
            source = "session"
        with catalog.session() as s:
            if sha and run_id_for(sha) == rid:
                row = upload_by_sha(s, sha)
                if row is None and ups:
                    up_src = store.data_dir / ups[0]
                    up_final = store.uploads_dir / up_src.name
                    if up_src != up_final and not up_final.exists():
                        os.link(up_src, up_final)
                    row = add_upload(s, sha256=sha, filename=meta.get("upload_filename", up_final.name),
                                     content_type=None, size_bytes=up_final.stat().st_size, path=store.key_of(up_final))
                upload_id = row.id if row is not None else None
                source = "scan" if meta.get("format") in ("dicom", "zip") else "upload"
            run = catalog_run(s, rid, final, meta=meta, source=source, data_dir=store.data_dir, upload_id=upload_id)
            run.recovered = meta.get("recovered") == "true"
        done = [key] + ([ups[0]] if upload_id and ups else [])
        for k in done:
            if k.startswith("quarantine/"):
                (store.data_dir / k).unlink()
        rep.recatalogued.append({"file": key, "run": rid, "upload": upload_id})
        side = verdicts_sidecar(store.key_of(final))
        for lst in (rep.unnamed,):
            for k in done + [side]:
                if k in lst:
                    lst.remove(k)
        rep.quarantined = [k for k in rep.quarantined if k not in done]


def remove(store: LocalStore, rep: FsckReport) -> None:
    """Delete every unnamed and quarantined file still reported (on request only)."""
    for key in rep.unnamed + rep.quarantined:
        (store.data_dir / key).unlink(missing_ok=True)
        rep.removed.append(key)
    rep.unnamed, rep.quarantined = [], []
    if store.quarantine_dir.is_dir():  # empty stamp folders
        for d in sorted(store.quarantine_dir.rglob("*"), key=lambda p: -len(p.parts)):
            if d.is_dir() and not any(d.iterdir()):
                d.rmdir()


def to_text(rep: FsckReport) -> str:
    lines = []
    for name, items in (("files without catalog rows", rep.unnamed), ("being written by a live ingest", rep.in_use),
                        ("quarantined", rep.quarantined)):
        for k in items:
            lines.append(f"{name}: {k}")
    for m in rep.missing:
        lines.append(f"{m['kind']} row without its file: {m['row']} -> {m['file']}")
    for m in rep.mismatched:
        lines.append(f"mismatch {m['what']}: {m['row']} {m['file']}: catalog {json.dumps(m['catalog'])}, "
                     f"file {json.dumps(m['file_value'])}")
    for r in rep.recatalogued:
        lines.append(f"recatalogued: {r['file']} -> {r['run']}")
    for r in rep.refused:
        lines.append(f"not recatalogued: {r['file']}: {r['why']}")
    for k in rep.removed:
        lines.append(f"removed: {k}")
    lines.append("clean" if rep.clean else "inconsistent")
    return "\n".join(lines)
