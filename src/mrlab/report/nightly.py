"""The nightly run: validate what is new or stale under the current spec (fanned out over
an executor, cached verdicts reused), build the report from the catalog page by page,
write it atomically as `<data_dir>/reports/<date>.{html,json,xml}` and list it."""

from __future__ import annotations

import json
import logging
import threading
import time
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime, timedelta
from datetime import date as Date
from pathlib import Path

from mrlab import progress
from mrlab.errors import Conflict, InvalidRequest, NotFound
from mrlab.report.build import build_report
from mrlab.report.content import Report
from mrlab.report.executor import ValidationExecutor, executor_label, make_executor, parse_executor
from mrlab.report.metrics import KEY_METRICS
from mrlab.report.regress import DriftRule
from mrlab.report.render import FORMATS, RENDERERS, parse_formats
from mrlab.store.catalog.nightly import (
    count_stale,
    first_passes,
    iter_metric_history,
    iter_report_pages,
    iter_scan_runs,
    iter_stale_run_ids,
    iter_twin_fits,
    previous_report,
    report_row,
    report_rows,
    save_report_row,
)
from mrlab.store.catalog.report_tables import NightlyReport
from mrlab.validate import load_spec

log = logging.getLogger(__name__)
_ONE_AT_A_TIME = threading.Lock()  # one report per process at a time (scheduler and REST)


def parse_date(text: str, name: str = "date") -> str:
    """'YYYY-MM-DD' checked and normalised (InvalidRequest naming `name` otherwise)."""
    try:
        return Date.fromisoformat(str(text)).isoformat()
    except ValueError:
        raise InvalidRequest(f"{name} must be a date YYYY-MM-DD, got {text!r}", field=name) from None


@dataclass(frozen=True)
class NightlyOptions:
    """What a nightly run covers and how. `since` None: since the previous report (every
    run if there is none). `workers` None: one process per CPU; 1: in this process.
    `executor` None: `MRLAB_NIGHTLY_EXECUTOR` (local, inprocess, dask-local, dask://host:port)."""

    date: str | None = None
    since: datetime | None = None
    formats: tuple[str, ...] = ("html", "json", "junit")
    workers: int | None = None
    spec_version: str | None = None
    drift: DriftRule = field(default_factory=DriftRule)
    lookback_days: int = 30
    page_size: int = 200
    out_dir: Path | None = None
    viewer_base: str = ""
    executor: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "formats", parse_formats(self.formats))
        if self.executor is not None:
            parse_executor(self.executor)  # InvalidRequest naming `executor`
        if self.date is not None:
            object.__setattr__(self, "date", parse_date(self.date))
        if self.since is not None and self.since.tzinfo is None:
            object.__setattr__(self, "since", self.since.replace(tzinfo=UTC))
        if self.lookback_days < 1:
            raise ValueError(f"lookback_days must be >= 1, got {self.lookback_days}")
        if self.page_size < 1:
            raise ValueError(f"page_size must be >= 1, got {self.page_size}")


@dataclass
class NightlyResult:
    report: Report
    paths: dict[str, Path]
    timings_s: dict[str, float]

    @property
    def regression(self) -> bool:
        return self.report.regression

    @property
    def exit_code(self) -> int:
        """0 clean; 1 a regression or a run that could not be validated."""
        return 1 if self.report.regression or self.report.errors else 0


def _utc(t: datetime) -> datetime:
    """SQLite hands back naive datetimes; the catalog stores UTC."""
    return t.replace(tzinfo=UTC) if t.tzinfo is None else t


def reports_dir(data_dir: Path) -> Path:
    return Path(data_dir) / "reports"


def run_nightly(services, options: NightlyOptions | None = None, *, executor: ValidationExecutor | None = None) -> NightlyResult:
    """Validate, build, write and catalogue the report of `options.date` (today, UTC)."""
    if not _ONE_AT_A_TIME.acquire(blocking=False):
        raise Conflict("a nightly report is already being generated in this process")
    try:
        return _run(services, options or NightlyOptions(), executor)
    finally:
        _ONE_AT_A_TIME.release()


def _run(services, opt: NightlyOptions, executor: ValidationExecutor | None) -> NightlyResult:
    from mrlab.services.validator import spec_digest  # deferred: start-up time (issue 19), loads mcap only when used

    t_start = time.perf_counter()
    day = opt.date or datetime.now(UTC).date().isoformat()
    spec = load_spec(opt.spec_version or services.settings.spec_version)  # SpecError before any fan-out
    digest = spec_digest(spec)
    prev = previous_report(services.catalog, day)
    since = opt.since or (_utc(prev.created_at) if prev else None)

    own = executor is None
    stale = count_stale(services.catalog, spec.version, digest)
    ex = executor if executor is not None else make_executor(services, opt.workers, expected_runs=stale,
                                                               executor=opt.executor)
    errors: dict[str, str] = {}
    validated: set[str] = set()
    try:
        progress.report("validate", 0, stale, "runs")
        for i, out in enumerate(ex.validate_many(iter_stale_run_ids(services.catalog, spec.version, digest,
                                                                    page=opt.page_size), spec.version), 1):
            progress.report("validate", i, max(stale, i), "runs")
            if out.error:
                errors[out.run_id] = out.error
                log.warning("nightly: %s not validated: %s", out.run_id, out.error)
            elif not out.cached:
                validated.add(out.run_id)
    finally:
        if own:
            ex.close()
    t_validate = time.perf_counter()
    now = datetime.now(UTC)  # the watermark: the next report takes what is newer than this

    end = Date.fromisoformat(day) + timedelta(days=1)
    end_ns = int(datetime(end.year, end.month, end.day, tzinfo=UTC).timestamp() * 1e9)
    start_ns = end_ns - opt.lookback_days * 86_400 * 10**9
    report = build_report(
        date=day, created_at=now.isoformat(), spec=spec, spec_digest=digest,
        since=since.isoformat(timespec="seconds") if since else None, previous_date=prev.date if prev else None,
        previous_failing=[tuple(p) for p in json.loads(prev.failing_json)] if prev else [],
        pages=iter_report_pages(services.catalog, spec.version, digest, since,
                                extra_ids=frozenset(errors), page=opt.page_size),
        history=iter_metric_history(services.catalog, spec.version, digest, [m.check for m in KEY_METRICS],
                                    start_ns, end_ns),
        errors=errors, validated=validated, rule=opt.drift,
        options={"drift": asdict(opt.drift), "lookback_days": opt.lookback_days, "workers": opt.workers,
                 "formats": list(opt.formats), "executor": executor_label(ex)},
        viewer_base=opt.viewer_base,
        first_passes=lambda pairs: first_passes(services.catalog, spec.version, digest, pairs))
    from mrlab.report.scan_section import (
        scan_trends,  # deferred: import cycle report.nightly -> report -> report.nightly
    )

    report.scan_trends = scan_trends(iter_scan_runs(services.catalog, start_ns, end_ns))
    from mrlab.report.twin_section import (
        twin_trends,  # deferred: import cycle report.nightly -> report -> report.nightly
    )

    report.twin_trends = twin_trends(iter_twin_fits(services.catalog, start_ns, end_ns))
    t_build = time.perf_counter()
    paths = write_report(services, report, opt.formats, out_dir=opt.out_dir)
    t_write = time.perf_counter()
    return NightlyResult(report, paths, {"validate": t_validate - t_start, "build": t_build - t_validate,
                                         "write": t_write - t_build, "total": t_write - t_start})


def write_report(services, report: Report, formats: tuple[str, ...], *, out_dir: Path | None = None) -> dict[str, Path]:
    """Render each format, publish atomically (temp + rename) and upsert the catalog row."""
    folder = reports_dir(services.store.data_dir)
    folder.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    for fmt in formats:
        data = RENDERERS[fmt](report).encode()
        final = folder / f"{report.date}{FORMATS[fmt]}"
        with services.store.writing(final, replace=True) as fh:  # a re-run of the date replaces it
            fh.write(data)
        paths[fmt] = final
        if out_dir is not None:
            copy = Path(out_dir) / final.name
            copy.parent.mkdir(parents=True, exist_ok=True)
            tmp = copy.with_name(f".{copy.name}.part")
            tmp.write_bytes(data)
            tmp.replace(copy)
    for stale in set(FORMATS) - set(formats):  # a re-run of the date without a format drops the old file
        (folder / f"{report.date}{FORMATS[stale]}").unlink(missing_ok=True)
    rc, vc = report.run_counts, report.verdict_counts
    save_report_row(services.catalog, NightlyReport(
        date=report.date, created_at=datetime.fromisoformat(report.created_at), spec_version=report.spec_version,
        spec_digest=report.spec_digest, n_runs=len(report.runs), n_validated=report.n_validated,
        n_pass=rc["pass"], n_fail=rc["fail"], n_inconclusive=rc["inconclusive"], n_errors=rc["error"],
        n_regressions=len(report.regressions), regression=report.regression, formats=",".join(formats),
        failing_json=json.dumps([list(p) for p in report.failing_pairs()])))
    log.info("nightly report %s: %d runs, %d regressions, verdicts %s", report.date, len(report.runs),
             len(report.regressions), vc)
    return paths


def list_reports(catalog, *, limit: int = 100) -> list[NightlyReport]:
    """Reports, newest date first."""
    return report_rows(catalog, limit=limit)


def get_report(catalog, date: str) -> NightlyReport:
    day = parse_date(date)
    row = report_row(catalog, day)
    if row is None:
        raise NotFound(f"no nightly report for {day}")
    return row


def report_file(services, date: str, fmt: str) -> Path:
    """The stored file of a report in `fmt` (html, json, junit)."""
    if fmt not in FORMATS:
        raise InvalidRequest(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}", field="format")
    row = get_report(services.catalog, date)
    if fmt not in row.formats.split(","):
        raise NotFound(f"the report of {row.date} was written as {row.formats}, not {fmt}")
    path = reports_dir(services.store.data_dir) / f"{row.date}{FORMATS[fmt]}"
    try:  # from the store (an S3 store: the bucket, any host's report; a cached copy revalidated)
        got: Path | None = services.store.local(services.store.key_of(path))
    except NotFound:
        got = None
    if got is None or not got.is_file():
        raise NotFound(f"the {fmt} file of the report of {row.date} is missing from the store "
                       f"({services.store.describe()})")
    return got


def report_summary(row: NightlyReport) -> dict:
    """A catalog row as JSON, with links to each stored format."""
    base = f"/api/v1/reports/{row.date}"
    return {"date": row.date, "created_at": _utc(row.created_at).isoformat(), "spec_version": row.spec_version,
            "n_runs": row.n_runs, "n_validated": row.n_validated,
            "runs": {"pass": row.n_pass, "fail": row.n_fail, "inconclusive": row.n_inconclusive, "error": row.n_errors},
            "n_regressions": row.n_regressions, "regression": row.regression, "formats": row.formats.split(","),
            "links": {f: f"{base}?format={f}" for f in row.formats.split(",")}}
