"""`mrlab ingest FILE|DIR`, `mrlab runs ls|show|edit|audit|export`: the same code path as
REST. `ingest` and `runs show` print a table (the run, and a scan's results); `--json` the
same content as the REST reply. The metadata flags derive from `mrlab.runmeta`."""

from __future__ import annotations

import argparse
import getpass
import json
import shutil
import sys
from pathlib import Path

from mrlab.errors import BadUpload, InvalidRequest
from mrlab.runmeta import EDITABLE, INPUTS, MetaFieldError, parse_meta
from mrlab.settings import get_settings


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("ingest", help="ingest a log file, or a DICOM file, zip or folder, into a run")
    p.add_argument("file", type=Path, help="a file; a folder is one DICOM upload (its DICOM files, recursively)")
    p.add_argument("--json", action="store_true", help="print the run as JSON (the REST reply) instead of a table")
    add_meta_flags(p, INPUTS)
    p.add_argument("--profile", type=Path, help="rig profile (TOML/JSON) mapping column names")
    p.add_argument("--recover", action="store_true", help="ingest the readable part of a truncated MCAP")
    p.set_defaults(func=ingest)

    r = sub.add_parser("runs", help="list, show and export runs")
    rs = r.add_subparsers(dest="runs_cmd", required=True)
    ls = rs.add_parser("ls", help="list runs")
    for flag in ("rig", "kind", "tag", "verdict", "source"):
        ls.add_argument(f"--{flag}")
    ls.add_argument("--limit", type=int, default=50)
    ls.add_argument("--json", action="store_true")
    ls.set_defaults(func=runs_ls)
    show = rs.add_parser("show", help="show one run")
    show.add_argument("run_id")
    show.add_argument("--json", action="store_true", help="print the run as JSON instead of a table")
    show.set_defaults(func=runs_show)
    ed = rs.add_parser("edit", help="mend a run's metadata (audited; re-validates when verdicts depend on it)")
    ed.add_argument("run_id")
    add_meta_flags(ed, EDITABLE, required=False)
    ed.add_argument("--tag", action="append", default=[], dest="add_tags", help="add this tag (repeatable)")
    ed.add_argument("--untag", action="append", default=[], dest="remove_tags", help="remove this tag (repeatable)")
    ed.add_argument("--clear", action="append", default=[], metavar="FIELD",
                    choices=[f.key for f in EDITABLE if not f.required and f.alias_of is None],
                    help="clear this field (repeatable)")
    ed.add_argument("--who", help="name recorded in the audit trail (default: your login name)")
    ed.set_defaults(func=runs_edit)
    au = rs.add_parser("audit", help="who changed which metadata field of a run, when")
    au.add_argument("run_id")
    au.add_argument("--json", action="store_true")
    au.set_defaults(func=runs_audit)
    ex = rs.add_parser("export", help="export a run's MCAP or a topic as CSV")
    ex.add_argument("run_id")
    ex.add_argument("--out", type=Path, required=True)
    ex.add_argument("--topic", help="export this topic as CSV instead of the MCAP")
    ex.add_argument("--start", type=float)
    ex.add_argument("--end", type=float)
    ex.set_defaults(func=runs_export)


def add_meta_flags(p: argparse.ArgumentParser, fields, *, required: bool = True) -> None:
    """One `--flag` per run metadata field (`mrlab.runmeta`), values parsed by the field."""
    for f in fields:
        if not f.cli:
            continue
        p.add_argument(*(f"--{c}" for c in f.cli), dest=f.key, metavar=f.unit.upper() if f.unit else None,
                       required=required and f.required, help=f.help())


def meta_args(args: argparse.Namespace, fields) -> dict[str, str]:
    """The metadata flags that were given, by field key."""
    return {f.key: getattr(args, f.key) for f in fields if f.cli and getattr(args, f.key, None) is not None}


def _services():
    from mrlab.service import Services

    return Services(get_settings())


def ingest(args: argparse.Namespace) -> int:
    from mrlab.ingest.columns import Profile
    from mrlab.ingest.meta import RunMeta
    from mrlab.mending import reupload_warnings

    if not args.file.is_file() and not args.file.is_dir():
        raise BadUpload("no such file or folder", file=str(args.file))
    try:
        meta = RunMeta(**parse_meta(meta_args(args, INPUTS)))
    except MetaFieldError as exc:
        raise BadUpload(exc.reason, field=exc.field) from None
    profile = Profile.load(args.profile) if args.profile else None
    from mrlab.api.models import RunOut
    from mrlab.store.catalog.runs import get_run

    svc = _services()
    notes: list[str] = []
    try:
        if args.file.is_dir():
            up, notes = _accept_folder(svc, args.file)
        else:
            up = svc.ingestor.accept_path(args.file)
        result = svc.ingest_now(up, meta, profile, recover=args.recover)
        with svc.catalog.session() as s:
            run = RunOut.of(get_run(s, result.run_id)).model_dump(mode="json")
    finally:
        svc.shutdown()
    warnings = notes + list(result.warnings)
    if not result.created:  # the same bytes again: name each field sent that the run does not have
        warnings += reupload_warnings(result.run_id, meta.sent(), run["metadata"])
    if args.json:
        print(json.dumps({"run_id": result.run_id, "created": result.created, "warnings": warnings, "run": run}))
    else:
        from mrlab.cli.tables import run_lines

        print("\n".join(run_lines(run, created=result.created, warnings=warnings)))
    return 0


def _accept_folder(svc, folder: Path):
    """A folder of DICOM files as one zip upload; the files left out are named."""
    from mrlab.ingest.bundle import bundle_folder

    b = bundle_folder(folder, svc.store.temp_path(".zip.part"))
    up = svc.ingestor.accept(b.path, filename=b.filename, content_type="application/zip", sha256=b.sha256)
    return up, [f"{folder / name}: not DICOM, left out" for name in b.skipped]


def runs_ls(args: argparse.Namespace) -> int:
    from mrlab.api.models import RunOut
    from mrlab.store.catalog.runs import RunFilter, list_runs

    svc = _services()
    f = RunFilter(rig=args.rig, kind=args.kind, tag=args.tag, verdict=args.verdict, source=args.source)
    with svc.catalog.session() as s:
        rows, total = list_runs(s, f, limit=args.limit)
        items = [RunOut.of(r) for r in rows]
    svc.shutdown()
    if args.json:
        print(json.dumps([i.model_dump(mode="json") for i in items], indent=2))
        return 0
    print(f"{'id':26} {'rig':12} {'kind':18} {'source':10} {'duration_s':>10} {'verdict':12}")
    for i in items:
        dur = f"{i.duration_s:.1f}" if i.duration_s is not None else "-"
        print(f"{i.id:26} {i.rig[:12]:12} {(i.kind or '-'):18} {i.source:10} {dur:>10} {i.verdict or '-':12}")
    print(f"({len(items)} of {total})")
    return 0


def runs_show(args: argparse.Namespace) -> int:
    from mrlab.api.models import RunOut
    from mrlab.store.catalog.runs import get_run

    svc = _services()
    with svc.catalog.session() as s:
        out = RunOut.of(get_run(s, args.run_id))
    svc.shutdown()
    if args.json:
        print(json.dumps(out.model_dump(mode="json"), indent=2))
    else:
        from mrlab.cli.tables import run_lines

        print("\n".join(run_lines(out.model_dump(mode="json"))))
    return 0


def runs_edit(args: argparse.Namespace) -> int:
    from mrlab.mending import mend_run

    body: dict = {**meta_args(args, EDITABLE), **{key: None for key in args.clear}}
    for op in ("add_tags", "remove_tags"):
        if getattr(args, op):
            body[op] = getattr(args, op)
    if not body:
        raise InvalidRequest("name at least one field to change (see mrlab runs edit --help)")
    svc = _services()
    try:
        result = mend_run(svc.catalog, svc.validator, args.run_id, body, who=args.who or f"cli:{getpass.getuser()}",
                          spec_version=svc.settings.spec_version, auto_validate=svc.settings.auto_validate)
    except MetaFieldError as exc:
        raise InvalidRequest(exc.reason, field=exc.field) from None
    finally:
        svc.shutdown()
    latest = result.validations[-1] if result.validations else None
    print(json.dumps({"run_id": result.run_id,
                      "changes": [{"field": c.field, "old": c.old_value, "new": c.new_value} for c in result.changes],
                      "verdict": latest["status"] if latest else None,
                      "spec_version": latest["spec_version"] if latest else None,
                      "warnings": result.warnings}, indent=2))
    return 0


def runs_audit(args: argparse.Namespace) -> int:
    from mrlab.store.catalog.runs import run_audit

    svc = _services()
    with svc.catalog.session() as s:
        rows = run_audit(s, args.run_id)
    svc.shutdown()
    if args.json:
        print(json.dumps([{"at": r.at.isoformat(), "who": r.who, "field": r.field, "old": r.old_value,
                           "new": r.new_value} for r in rows], indent=2))
        return 0
    for r in rows:
        print(f"{r.at:%Y-%m-%d %H:%M:%S}  {r.who:20} {r.field:20} {r.old_value!s:>12} -> {r.new_value!s}")
    print(f"({len(rows)} changes)")
    return 0


def runs_export(args: argparse.Namespace) -> int:
    from mrlab.store.catalog.runs import get_run
    from mrlab.store.topics import write_csv

    svc = _services()
    with svc.catalog.session() as s:
        run = get_run(s, args.run_id)
    path = svc.store.local(run.mcap_path)
    if args.topic:
        tmp = args.out.with_name(f".{args.out.name}.part")
        with open(tmp, "w", newline="") as fh:  # a minute at a time: memory bounded by the window
            write_csv(path, "/" + args.topic.lstrip("/"), fh, run_start_ns=run.start_ns or 0,
                      run_end_ns=run.end_ns or run.start_ns or 0, start_s=args.start, end_s=args.end)
        tmp.replace(args.out)
    else:
        shutil.copyfile(path, args.out)
    svc.shutdown()
    print(f"wrote {args.out}", file=sys.stderr)
    return 0
