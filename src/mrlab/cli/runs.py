"""`mrlab ingest FILE|DIR`, `mrlab runs ls|show|edit|audit|export|rm`: the same code path as
REST. Text by default (the run, a scan's results as tables); `--json` gives the REST
reply's content. The metadata options derive from `mrlab.runmeta`."""

from __future__ import annotations

import getpass
import os
import shutil
import sys
from pathlib import Path
from typing import Any

import click

from mrlab.cli.common import (
    bars,
    blas_one_thread,
    emit,
    json_option,
    meta_options,
    meta_values,
    one_shot_gc,
    one_shot_started,
)
from mrlab.runmeta import EDITABLE, INPUTS

CLEARABLE = [f.key for f in EDITABLE if not f.required and f.alias_of is None]


def _services(settings=None):
    from mrlab.services import Services  # deferred: start-up of mrlab runs (issue 19)
    from mrlab.settings import get_settings  # deferred: start-up of mrlab runs (issue 19)

    return Services(settings if settings is not None else get_settings())


@click.command("ingest")
@click.argument("file", type=click.Path(path_type=Path))
@json_option
@meta_options(INPUTS)
@click.option("--profile", type=click.Path(path_type=Path, dir_okay=False),
              help="Rig profile (TOML/JSON) mapping column names.")
@click.option("--recover", is_flag=True, help="Ingest the readable part of a truncated MCAP.")
def ingest(file: Path, as_json: bool, profile: Path | None, recover: bool, **meta: Any) -> int:
    """Ingest FILE (a log file, a DICOM file or zip) or a folder (one DICOM upload of its
    DICOM files, recursively) into a run; the same bytes again give the same run."""
    one_shot_gc(starting=True)  # on again once the service is up (`_ingest`)
    blas_one_thread()
    try:
        return _command(file, as_json, profile, recover, meta)
    finally:
        one_shot_started(freeze=False)  # collection on, also when refused early (an in-process caller keeps it)


def _command(file: Path, as_json: bool, profile: Path | None, recover: bool, meta: dict[str, Any]) -> int:
    from mrlab.settings import get_settings  # deferred: start-up of mrlab runs (issue 19)

    if not file.is_file() and not file.is_dir():
        from mrlab.errors import NotFound  # deferred: start-up of mrlab runs (issue 19)

        raise NotFound(f"{file}: no such file or folder")
    from mrlab.errors import BadUpload  # deferred: start-up of mrlab runs (issue 19)
    from mrlab.runmeta import MetaFieldError, parse_meta  # deferred: start-up of mrlab runs (issue 19)

    try:  # refused before any copying
        meta = parse_meta(meta_values(meta, INPUTS))
    except MetaFieldError as exc:
        raise BadUpload(exc.reason, field=exc.field) from None
    settings = get_settings()
    with bars(file.name):
        # the copy (hashed on the way) and a tabular file's parse start now, in a worker
        # thread, while this one loads the service (`ingest.early`)
        early = _early(file, settings, profile) if file.is_file() else None
        try:
            return _ingest(file, settings, early, as_json, profile, recover, meta)
        finally:
            if early is not None:
                early.close()


def _early(file: Path, settings, profile: Path | None):
    """The early copy and parse of a file into the local store's temp folder (None for a
    bucket store: its temp folder is the service's to choose)."""
    if settings.store_url and not settings.store_url.startswith("file://"):
        return None
    from mrlab.ingest.early import EarlyIngest  # deferred: start-up of mrlab runs (issue 19)
    from mrlab.store.files import open_store  # deferred: start-up of mrlab runs (issue 19)
    from mrlab.store.private import UMASK  # deferred: start-up of mrlab runs (issue 19)

    # the umask `Services` sets first (its `make_private` then walks the folder, once): the
    # folders made here are born private, and the copy is created 0600
    os.umask(UMASK)
    store = open_store(settings.data_dir, settings.store_url, cache_max_bytes=settings.cache_max_bytes)
    return EarlyIngest(file, store, settings.ingest_limits(), profile).start()


def _ingest(file: Path, settings, early, as_json: bool, profile: Path | None, recover: bool,
            meta: dict[str, Any]) -> int:
    from mrlab.ingest.columns import Profile  # deferred: start-up of mrlab runs (issue 19)
    from mrlab.ingest.meta import RunMeta  # deferred: start-up of mrlab runs (issue 19)
    from mrlab.services.mending import reupload_warnings  # deferred: start-up of mrlab runs (issue 19)

    run_meta = RunMeta(**meta)  # the canonical values `parse_meta` gave
    prof = Profile.load(profile) if profile else None
    from mrlab.store.catalog.records import run_json  # deferred: start-up of mrlab runs (issue 19)
    from mrlab.store.catalog.runs import get_run  # deferred: start-up of mrlab runs (issue 19)

    svc = _services(settings)
    one_shot_started()
    notes: list[str] = []
    try:
        if file.is_dir():
            up, notes = _accept_folder(svc, file)
        elif early is not None and early.tmp.parent == svc.store.tmp_dir:
            svc.prepare_ingest(run_meta)  # while the early parse makes its first block (`copied` waits for it)
            tmp, sha = early.copied()
            up = svc.ingestor.accept(tmp, filename=file.name, content_type=None, sha256=sha)
        else:
            up = svc.ingestor.accept_path(file)
        result = svc.ingest_now(up, run_meta, prof, recover=recover)
        with svc.catalog.session() as s:
            run = run_json(get_run(s, result.run_id))  # RunOut's JSON without building the pydantic models
    finally:
        svc.shutdown()
    warnings = notes + list(result.warnings)
    if not result.created:  # the same bytes again: name each field sent that the run does not have
        warnings += reupload_warnings(result.run_id, run_meta.sent(), run["metadata"])

    def text():
        from mrlab.cli.tables import run_lines  # deferred: start-up of mrlab runs (issue 19)

        return run_lines(run, created=result.created, warnings=warnings)

    emit({"run_id": result.run_id, "created": result.created, "warnings": warnings, "run": run}, as_json, text)
    return 0


def _accept_folder(svc, folder: Path):
    """A folder of DICOM files as one zip upload; the files left out are named."""
    from mrlab.ingest.bundle import bundle_folder  # deferred: start-up of mrlab runs (issue 19)

    b = bundle_folder(folder, svc.store.temp_path(".zip.part"))
    up = svc.ingestor.accept(b.path, filename=b.filename, content_type="application/zip", sha256=b.sha256)
    return up, [f"{folder / name}: not DICOM, left out" for name in b.skipped]


@click.group("runs")
def runs() -> None:
    """List, show, edit, audit, export and delete runs."""


@runs.command("ls")
@click.option("--rig", help="Only runs of this rig.")
@click.option("--kind", help="Only runs of this kind (e.g. staircase, chirp).")
@click.option("--tag", help="Only runs carrying this tag.")
@click.option("--verdict", type=click.Choice(["pass", "fail", "inconclusive"]), help="Only runs with this verdict.")
@click.option("--source", help="Only runs from this source (upload, simulation, session).")
@click.option("--sort", default="-start", show_default=True,
              help="Order: start, duration, rig, kind or catalogued, '-' first for descending.")
@click.option("--limit", type=click.IntRange(1, 500), default=50, show_default=True, help="At most this many runs.")
@click.option("--offset", type=click.IntRange(0), default=0, show_default=True, help="Skip this many runs first.")
@json_option
def runs_ls(rig, kind, tag, verdict, source, sort, limit, offset, as_json) -> int:
    """List runs, newest first (one line each; --json: the REST page's items)."""
    from mrlab.services.quick import runs_page  # deferred: start-up of mrlab runs (issue 19)

    page = runs_page(rig=rig, kind=kind, tag=tag, verdict=verdict, source=source, limit=limit, offset=offset, sort=sort)
    if page is not None:  # a SQLite catalog at head: read without SQLAlchemy
        items, total = page
    else:
        from mrlab.api.bodies import RunOut  # deferred: start-up of mrlab runs (issue 19)
        from mrlab.store.catalog.runs import RunFilter, list_runs  # deferred: start-up of mrlab runs (issue 19)

        svc = _services()
        try:
            f = RunFilter(rig=rig, kind=kind, tag=tag, verdict=verdict, source=source)
            with svc.catalog.session() as s:
                rows, total = list_runs(s, f, limit=limit, offset=offset, sort=sort)
                items = [RunOut.of(r).model_dump(mode="json") for r in rows]
        finally:
            svc.shutdown()

    def text():
        yield f"{'id':26} {'rig':12} {'kind':18} {'source':10} {'duration_s':>10} {'verdict':12}"
        for i in items:
            dur = f"{i['duration_s']:.1f}" if i["duration_s"] is not None else "-"
            yield (f"{i['id']:26} {i['rig'][:12]:12} {(i['kind'] or '-'):18} {i['source']:10} {dur:>10} "
                   f"{i['verdict'] or '-':12}")
        yield f"({len(items)} of {total})"

    emit(items, as_json, text)
    return 0


@runs.command("show")
@click.argument("run_id")
@json_option
def runs_show(run_id: str, as_json: bool) -> int:
    """Show one run: its metadata, topics, verdict and scan results."""
    from mrlab.services.quick import run_record  # deferred: start-up of mrlab runs (issue 19)

    out = run_record(run_id)  # a SQLite catalog at head: read without SQLAlchemy
    if out is None:
        from mrlab.api.bodies import RunOut  # deferred: start-up of mrlab runs (issue 19)
        from mrlab.store.catalog.runs import get_run  # deferred: start-up of mrlab runs (issue 19)

        svc = _services()
        try:
            with svc.catalog.session() as s:
                out = RunOut.of(get_run(s, run_id)).model_dump(mode="json")
        finally:
            svc.shutdown()

    def text():
        from mrlab.cli.tables import run_lines  # deferred: start-up of mrlab runs (issue 19)

        return run_lines(out)

    emit(out, as_json, text)
    return 0


@runs.command("edit")
@click.argument("run_id")
@meta_options(EDITABLE, required=False)
@click.option("--tag", "add_tags", multiple=True, help="Add this tag (repeatable).")
@click.option("--untag", "remove_tags", multiple=True, help="Remove this tag (repeatable).")
@click.option("--clear", multiple=True, type=click.Choice(CLEARABLE), metavar="FIELD",
              help=f"Clear this field (repeatable): {', '.join(CLEARABLE)}.")
@click.option("--who", help="Name recorded in the audit trail (default: cli:<your login name>).")
@json_option
def runs_edit(run_id: str, add_tags, remove_tags, clear, who, as_json: bool, **meta: Any) -> int:
    """Mend a run's metadata (audited; re-validates when verdicts depend on it)."""
    from mrlab.errors import InvalidRequest  # deferred: start-up of mrlab runs (issue 19)
    from mrlab.runmeta import MetaFieldError  # deferred: start-up of mrlab runs (issue 19)
    from mrlab.services.mending import mend_run  # deferred: start-up of mrlab runs (issue 19)

    body: dict = {**meta_values(meta, EDITABLE), **{key: None for key in clear}}
    if add_tags:
        body["add_tags"] = list(add_tags)
    if remove_tags:
        body["remove_tags"] = list(remove_tags)
    if not body:
        raise click.UsageError("name at least one field to change (see mrlab runs edit --help)")
    svc = _services()
    try:
        result = mend_run(svc.catalog, svc.validator, run_id, body, who=who or f"cli:{getpass.getuser()}",
                          spec_version=svc.settings.spec_version, auto_validate=svc.settings.auto_validate)
    except MetaFieldError as exc:
        raise InvalidRequest(exc.reason, field=exc.field) from None
    finally:
        svc.shutdown()
    latest = result.validations[-1] if result.validations else None
    changes = [{"field": c.field, "old": c.old_value, "new": c.new_value} for c in result.changes]
    verdict = latest.status if latest else None
    spec_version = latest.spec_version if latest else None
    out = {"run_id": result.run_id, "changes": changes, "verdict": verdict, "spec_version": spec_version,
           "warnings": result.warnings}

    def text():
        for c in changes:
            yield f"{run_id}  {c['field']:20} {c['old']!s:>12} -> {c['new']!s}"
        if verdict:
            yield f"re-validated: {verdict} under spec {spec_version}"
        for w in result.warnings:
            yield f"warning: {w}"
        yield f"({len(changes)} changes)"

    emit(out, as_json, text)
    return 0


@runs.command("audit")
@click.argument("run_id")
@json_option
def runs_audit(run_id: str, as_json: bool) -> int:
    """Who changed which metadata field of a run, when."""
    from mrlab.store.catalog.runs import run_audit  # deferred: start-up of mrlab runs (issue 19)

    svc = _services()
    try:
        with svc.catalog.session() as s:
            rows = [{"at": r.at.isoformat(), "who": r.who, "field": r.field, "old": r.old_value, "new": r.new_value}
                    for r in run_audit(s, run_id)]
    finally:
        svc.shutdown()

    def text():
        for r in rows:
            yield f"{str(r['at'])[:19].replace('T', ' ')}  {r['who']:20} {r['field']:20} {r['old']!s:>12} -> {r['new']!s}"
        yield f"({len(rows)} changes)"

    emit(rows, as_json, text)
    return 0


@runs.command("rm")
@click.argument("run_id")
@click.option("--yes", "-y", is_flag=True, help="Delete without asking (needed when stdin is not a terminal).")
@click.option("--who", help="Name recorded in the audit trail (default: cli:<your login name>).")
@json_option
def runs_rm(run_id: str, yes: bool, who: str | None, as_json: bool) -> int:
    """Delete a run: its catalog row, MCAP, verdicts, upload and cached exports (audited;
    refused while a job on it runs). The audit trail stays: `mrlab runs audit RUN`."""

    from mrlab.services.deletion import delete_run  # deferred: start-up of mrlab runs (issue 19)

    if not yes:
        if not sys.stdin.isatty():
            raise click.UsageError(f"deleting {run_id} cannot be undone: pass --yes to confirm")
        click.confirm(f"Delete run {run_id} and its files? This cannot be undone", abort=True, err=True)
    svc = _services()
    try:
        d = delete_run(svc.catalog, svc.store, run_id, who=who or f"cli:{getpass.getuser()}")
    finally:
        svc.shutdown()
    out = {"run_id": d.run_id, "files": d.files, "cache_files": d.cache_files, "cancelled_jobs": d.cancelled_jobs,
           "upload_removed": d.upload_removed}

    def text():
        for key in d.files + d.cache_files:
            yield f"removed {key}"
        for job_id in d.cancelled_jobs:
            yield f"cancelled queued job {job_id}"
        yield f"deleted {run_id} ({len(d.files)} files, {len(d.cache_files)} cached exports)"

    emit(out, as_json, text)
    return 0


@runs.command("export")
@click.argument("run_id")
@click.option("--out", type=click.Path(path_type=Path, dir_okay=False), required=True, help="File to write.")
@click.option("--topic", help="Export this topic as CSV instead of the MCAP.")
@click.option("--start", type=float, help="CSV window start, s since the run's first sample (inclusive).")
@click.option("--end", type=float, help="CSV window end, s since the run's first sample (exclusive).")
@json_option
def runs_export(run_id: str, out: Path, topic: str | None, start, end, as_json: bool) -> int:
    """Export a run's MCAP, or one topic as CSV over [start, end)."""
    from mrlab.store.catalog.runs import get_run  # deferred: start-up of mrlab runs (issue 19)
    from mrlab.store.topics import write_csv  # deferred: start-up of mrlab runs (issue 19)

    svc = _services()
    try:
        with svc.catalog.session() as s:
            run = get_run(s, run_id)
        path = svc.store.local(run.mcap_path)
        rows = None
        with bars(run_id):
            if topic:
                tmp = out.with_name(f".{out.name}.part")
                with open(tmp, "w", newline="") as fh:  # a minute at a time: memory bounded by the window
                    rows = write_csv(path, "/" + topic.lstrip("/"), fh, run_start_ns=run.start_ns or 0,
                                     run_end_ns=run.end_ns or run.start_ns or 0, start_s=start, end_s=end)
                tmp.replace(out)
            else:
                _copy(path, out)
    finally:
        svc.shutdown()
    emit({"run_id": run_id, "out": str(out), "topic": topic, "rows": rows, "bytes": out.stat().st_size}, as_json,
         lambda: [f"wrote {out}" + (f" ({rows} rows)" if rows is not None else "")])
    return 0


def _copy(src: Path, dst: Path, chunk: int = 8 << 20) -> None:
    """Copy a file in chunks, telling `mrlab.progress` how far it got; atomic at `dst`."""
    from mrlab import progress  # deferred: start-up of mrlab runs (issue 19)

    total = src.stat().st_size
    tmp = dst.with_name(f".{dst.name}.part")
    done = 0
    with open(src, "rb") as fi, open(tmp, "wb") as fo:
        while block := fi.read(chunk):
            fo.write(block)
            done += len(block)
            progress.report("export", done, total, "B")
    shutil.copymode(src, tmp)
    tmp.replace(dst)
