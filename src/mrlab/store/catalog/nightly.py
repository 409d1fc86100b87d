"""The nightly report's repository: its queries streamed in pages (keyset on run id) so
memory stays bounded by the page size, not the catalog (runs lacking a verdict under the
current spec, the runs a report covers with their verdict rows, key-metric history), and
the `reports` rows (one per date) it lists and replaces."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import and_, exists, false, func, or_, select

from mrlab.store.catalog import Catalog
from mrlab.store.catalog.report_tables import NightlyReport
from mrlab.store.catalog.tables import Run, Validation, VerdictRow


def _current(version: str, digest: str):
    """Subquery (run_id, vid): the newest validation of each run under exactly this spec."""
    return (select(Validation.run_id.label("run_id"), func.max(Validation.id).label("vid"))
            .where(Validation.spec_version == version, Validation.spec_digest == digest)
            .group_by(Validation.run_id).subquery())


def previous_report(catalog: Catalog, date: str) -> NightlyReport | None:
    """The newest report dated before `date` (YYYY-MM-DD)."""
    with catalog.session() as s:
        return s.scalar(select(NightlyReport).where(NightlyReport.date < date)
                        .order_by(NightlyReport.date.desc()).limit(1))


def _stale(version: str, digest: str):
    return ~exists().where(Validation.run_id == Run.id, Validation.spec_version == version,
                           Validation.spec_digest == digest)


def count_stale(catalog: Catalog, version: str, digest: str) -> int:
    """How many runs lack a validation under this spec version and digest."""
    with catalog.session() as s:
        return int(s.scalar(select(func.count()).select_from(Run).where(_stale(version, digest))) or 0)


def iter_stale_run_ids(catalog: Catalog, version: str, digest: str, *, page: int = 200) -> Iterator[str]:
    """Ids of runs with no validation under this spec version and digest (new runs, and
    older runs whose spec changed), in id order, one page of ids per query."""
    stale = _stale(version, digest)
    after = ""
    while True:
        with catalog.session() as s:
            ids = list(s.scalars(select(Run.id).where(stale, Run.id > after).order_by(Run.id).limit(page)))
        yield from ids
        if len(ids) < page:
            return
        after = ids[-1]


@dataclass
class RunRows:
    """One run of a page with its current validation (None: never validated) and verdicts."""

    run_id: str
    rig: str
    kind: str | None
    start_ns: int | None
    overall: str | None
    counts: dict[str, int] | None
    verdicts: list[tuple[str, str, float | None, float | None, str | None, str | None]]  # check, status, value, threshold, unit, reason


def iter_report_pages(catalog: Catalog, version: str, digest: str, since: datetime | None, *,
                      extra_ids: frozenset[str] = frozenset(), page: int = 200) -> Iterator[list[RunRows]]:
    """Pages of the runs a report covers: catalogued, started or (re)validated at or after
    `since` (every run when None), plus `extra_ids`; each with its verdict rows."""
    cur = _current(version, digest)
    cond = []
    if since is not None:
        since_ns = int(since.timestamp() * 1e9)
        cond = [or_(Run.created_at >= since, Run.start_ns >= since_ns, Validation.created_at >= since,
                    Run.id.in_(sorted(extra_ids)) if extra_ids else false())]
    after = ""
    while True:
        with catalog.session() as s:
            q = (select(Run.id, Run.rig, Run.kind, Run.start_ns, Validation.id, Validation.overall,
                        Validation.n_pass, Validation.n_fail, Validation.n_inconclusive, Validation.n_not_applicable)
                 .outerjoin(cur, cur.c.run_id == Run.id).outerjoin(Validation, Validation.id == cur.c.vid)
                 .where(Run.id > after, *cond).order_by(Run.id).limit(page))
            rows = s.execute(q).all()
            vids = [r[4] for r in rows if r[4] is not None]
            by_vid: dict[int, list] = {v: [] for v in vids}
            if vids:
                for vid, check, status, value, thr, unit, reason in s.execute(
                        select(VerdictRow.validation_id, VerdictRow.check_id, VerdictRow.status, VerdictRow.value,
                               VerdictRow.threshold, VerdictRow.unit, VerdictRow.reason)
                        .where(VerdictRow.validation_id.in_(vids)).order_by(VerdictRow.id)):
                    by_vid[vid].append((check, status, value, thr, unit, reason))
        out = [RunRows(rid, rig, kind, start, overall,
                       None if vid is None else {"pass": npass, "fail": nfail, "inconclusive": ninc,
                                                 "not_applicable": nna or 0},
                       by_vid.get(vid, []))
               for rid, rig, kind, start, vid, overall, npass, nfail, ninc, nna in rows]
        if out:
            yield out
        if len(rows) < page:
            return
        after = rows[-1][0]


def iter_metric_history(catalog: Catalog, version: str, digest: str, checks: Sequence[str],
                        start_ns: int, end_ns: int, *, batch: int = 2000) -> Iterator[tuple]:
    """(rig, check_id, start_ns, run_id, value, status, unit, threshold) of the verdicts of
    `checks` (exact check ids, or prefixes ending in '.': `report.metrics.KeyMetric.check`)
    of runs started in [start_ns, end_ns), ordered by rig, check, start time."""
    cur = _current(version, digest)
    match = or_(*[VerdictRow.check_id.startswith(c, autoescape=True) if c.endswith(".") else VerdictRow.check_id == c
                  for c in checks])
    q = (select(Run.rig, VerdictRow.check_id, Run.start_ns, Run.id, VerdictRow.value, VerdictRow.status,
                VerdictRow.unit, VerdictRow.threshold)
         .join(cur, cur.c.run_id == Run.id).join(VerdictRow, VerdictRow.validation_id == cur.c.vid)
         .where(and_(match, Run.start_ns >= start_ns, Run.start_ns < end_ns))
         .order_by(Run.rig, VerdictRow.check_id, Run.start_ns, Run.id))
    with catalog.session() as s:
        yield from s.execute(q.execution_options(yield_per=batch))


def first_passes(catalog: Catalog, version: str, digest: str, pairs: set[tuple[str, str]], *,
                 batch: int = 400) -> dict[tuple[str, str], tuple[int, str]]:
    """For each (rig, check_id): the start time and run of its earliest passing verdict
    under this spec (pairs that never passed are absent). A failure is a regression
    only when its check passed on that rig before (`report.build`)."""
    out: dict[tuple[str, str], tuple[int, str]] = {}
    checks = sorted({c for _, c in pairs})
    cur = _current(version, digest)
    for i in range(0, len(checks), batch):
        part = checks[i:i + batch]
        q = (select(Run.rig, VerdictRow.check_id, func.min(Run.start_ns))
             .join(cur, cur.c.run_id == Run.id).join(VerdictRow, VerdictRow.validation_id == cur.c.vid)
             .where(VerdictRow.status == "pass", VerdictRow.check_id.in_(part), Run.start_ns.is_not(None))
             .group_by(Run.rig, VerdictRow.check_id))
        with catalog.session() as s:
            found = [(rig, check, t) for rig, check, t in s.execute(q) if (rig, check) in pairs]
            for rig, check, t in found:
                rid = s.scalar(select(Run.id).join(cur, cur.c.run_id == Run.id)
                               .join(VerdictRow, VerdictRow.validation_id == cur.c.vid)
                               .where(Run.rig == rig, Run.start_ns == t, VerdictRow.check_id == check,
                                      VerdictRow.status == "pass").order_by(Run.id).limit(1))
                if t is not None and rid is not None:  # both are: the pair was found with a start time
                    out[(rig, check)] = (int(t), rid)
    return out


def iter_scan_runs(catalog: Catalog, start_ns: int, end_ns: int, *, batch: int = 500) -> Iterator[tuple]:
    """(run_id, start_ns, metadata_json) of MR scan runs started in [start_ns, end_ns), in
    time order (their results record feeds the report's scan section)."""
    q = (select(Run.id, Run.start_ns, Run.metadata_json)
         .where(Run.kind == "mr_scan", Run.start_ns >= start_ns, Run.start_ns < end_ns)
         .order_by(Run.start_ns, Run.id))
    with catalog.session() as s:
        yield from s.execute(q.execution_options(yield_per=batch))


def iter_twin_fits(catalog: Catalog, start_ns: int, end_ns: int, *, batch: int = 500) -> Iterator[tuple]:
    """(twin run id, start_ns, rig, metadata_json) of digital-twin runs (`runs.twin_of`) started
    in [start_ns, end_ns), in time order (their fits feed the report's twin-drift section)."""
    q = (select(Run.id, Run.start_ns, Run.rig, Run.metadata_json)
         .where(Run.twin_of.is_not(None), Run.start_ns >= start_ns, Run.start_ns < end_ns)
         .order_by(Run.start_ns, Run.id))
    with catalog.session() as s:
        yield from s.execute(q.execution_options(yield_per=batch))


def save_report_row(catalog: Catalog, row: NightlyReport) -> None:
    """Add the report row of its date, replacing a re-run date's row."""
    with catalog.session() as s:
        s.merge(row)


def report_rows(catalog: Catalog, *, limit: int = 100) -> list[NightlyReport]:
    """Report rows, newest date first."""
    with catalog.session() as s:
        return list(s.scalars(select(NightlyReport).order_by(NightlyReport.date.desc()).limit(limit)))


def report_row(catalog: Catalog, date: str) -> NightlyReport | None:
    """The report row of `date` (YYYY-MM-DD), if one was written."""
    with catalog.session() as s:
        return s.get(NightlyReport, date)
