"""`mrlab ingest FILE|DIR`, `mrlab runs ls|show|export`: the same code path as REST.
`ingest` and `runs show` print a table (the run, and a scan's results); `--json` the
same content as the REST reply."""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

from pydantic import ValidationError

from mrlab.errors import BadUpload
from mrlab.settings import get_settings


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("ingest", help="ingest a log file, or a DICOM file, zip or folder, into a run")
    p.add_argument("file", type=Path, help="a file; a folder is one DICOM upload (its DICOM files, recursively)")
    p.add_argument("--json", action="store_true", help="print the run as JSON (the REST reply) instead of a table")
    p.add_argument("--rig", required=True)
    p.add_argument("--kind")
    p.add_argument("--tubing-m", type=float, dest="tubing_length_m")
    p.add_argument("--tubing-ft", type=float, dest="tubing_length_ft")
    p.add_argument("--fluid")
    p.add_argument("--operator")
    p.add_argument("--notes")
    p.add_argument("--tags", default="")
    p.add_argument("--clock-epoch", dest="clock_epoch_ns", help="Unix ns, Unix s or ISO 8601 of t = 0")
    p.add_argument("--configuration")
    p.add_argument("--baseline-run")
    p.add_argument("--angle-feedback-on-s", type=float, dest="angle_feedback_on_s",
                   help="run time (s) the angle feedback was switched on (C3), when not logged")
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
    ex = rs.add_parser("export", help="export a run's MCAP or a topic as CSV")
    ex.add_argument("run_id")
    ex.add_argument("--out", type=Path, required=True)
    ex.add_argument("--topic", help="export this topic as CSV instead of the MCAP")
    ex.add_argument("--start", type=float)
    ex.add_argument("--end", type=float)
    ex.set_defaults(func=runs_export)


def _services():
    from mrlab.service import Services

    return Services(get_settings())


def ingest(args: argparse.Namespace) -> int:
    from mrlab.ingest.columns import Profile
    from mrlab.ingest.meta import RunMeta

    if not args.file.is_file() and not args.file.is_dir():
        raise BadUpload("no such file or folder", file=str(args.file))
    fields = {k: getattr(args, k) for k in ("rig", "kind", "tubing_length_m", "tubing_length_ft", "fluid", "operator",
                                             "notes", "tags", "clock_epoch_ns", "configuration", "baseline_run",
                                             "angle_feedback_on_s")}
    try:
        meta = RunMeta(**{k: v for k, v in fields.items() if v not in (None, "")})
    except ValidationError as exc:
        err = exc.errors()[0]
        raise BadUpload(err["msg"], field=".".join(map(str, err["loc"]))) from None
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
