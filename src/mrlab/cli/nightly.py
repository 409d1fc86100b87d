"""`mrlab nightly [--since DATE] [--out DIR] [--format html,json,junit] [--workers N] [--executor E]`:
validate new and stale runs, write the night's report; exit 5 (spec failed) on a
regression, 1 when a run could not be validated, 0 otherwise."""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

import click

from mrlab.cli import exits
from mrlab.cli.common import bars, emit, json_option


class SinceType(click.ParamType):
    """DATE (YYYY-MM-DD, midnight UTC) or an ISO 8601 time."""

    name = "DATE"

    def convert(self, value, param, ctx):
        if isinstance(value, datetime):
            return value
        try:
            t = datetime.fromisoformat(str(value).replace("Z", "+00:00"))
        except ValueError:
            self.fail(f"must be YYYY-MM-DD or an ISO 8601 time, got {value!r}", param, ctx)
        return t if t.tzinfo else t.replace(tzinfo=UTC)


@click.command("nightly", epilog="Exit status: 0 clean, 5 a regression, 1 a run could not be validated.")
@click.option("--since", type=SinceType(),
              help="Take runs catalogued, started or validated since DATE (default: since the previous report).")
@click.option("--out", type=click.Path(path_type=Path, file_okay=False), help="Also copy the report files here.")
@click.option("--format", "formats", default="html,json,junit", show_default=True,
              help="Comma list of html, json, junit.")
@click.option("--date", help="Report date YYYY-MM-DD (default: today, UTC).")
@click.option("--spec", help="Spec version (default: configured, else latest).")
@click.option("--workers", type=click.IntRange(1), default=None,
              help="Validation processes (default: one per CPU; 1 = in this process).")
@click.option("--executor", default=None,
              help="Where validations run: local (process pool), inprocess, dask-local (a Dask LocalCluster of "
                   "--workers processes) or dask://host:port (an existing Dask scheduler); default "
                   "MRLAB_NIGHTLY_EXECUTOR, else local.")
@click.option("--drift", type=float, default=0.25, show_default=True,
              help="Flag a key metric moved more than this fraction from its trailing median.")
@click.option("--trailing", type=click.IntRange(1), default=5, show_default=True, help="Runs in the trailing median.")
@click.option("--lookback-days", type=click.IntRange(1), default=30, show_default=True,
              help="Days of history in the trend plots.")
@json_option
def nightly(since, out, formats, date, spec, workers, executor, drift, trailing, lookback_days, as_json) -> int:
    """Validate every run since the last report (and older runs whose spec changed), then
    write <data_dir>/reports/<date>.{html,json,xml}."""
    from mrlab.report import DriftRule, NightlyOptions, run_nightly  # deferred: start-up of mrlab nightly (issue 19)
    from mrlab.services import Services  # deferred: start-up of mrlab nightly (issue 19)
    from mrlab.settings import get_settings  # deferred: start-up of mrlab nightly (issue 19)

    opts = NightlyOptions(
        date=date, since=since, formats=formats, workers=workers, spec_version=spec,
        drift=DriftRule(fraction=drift, trailing=trailing, min_history=min(3, trailing)),
        lookback_days=lookback_days, out_dir=out, executor=executor)
    svc = Services(get_settings(auto_validate=False))
    try:
        with bars("nightly"):
            result = run_nightly(svc, opts)
    finally:
        svc.shutdown()
    r = result.report
    rc = r.run_counts
    code = exits.SPEC_FAILED if r.regressions else exits.ERROR if r.errors else exits.OK

    def text():
        yield (f"nightly {r.date}: {len(r.runs)} runs ({r.n_validated} validated now) under spec {r.spec_version}: "
               f"{rc['pass']} pass, {rc['fail']} fail, {rc['inconclusive']} inconclusive, {rc['error']} error; "
               f"{len(r.regressions)} regression(s) in {result.timings_s['total']:.1f} s")
        for g in r.regressions:
            yield f"  {'NEW ' if g.new else 'known'} {g.kind:11} {g.rig:12} {g.run_id} {g.check_id}: {g.reason}"
        for e in r.errors:
            yield f"  ERROR {e.rig:12} {e.run_id}: {e.error}"
        for fmt, path in result.paths.items():
            yield f"  {fmt:5} {path}"

    emit({"date": r.date, "spec_version": r.spec_version, "runs": len(r.runs), "validated": r.n_validated,
          "counts": rc, "regressions": [{"new": g.new, "kind": g.kind, "rig": g.rig, "run_id": g.run_id,
                                         "check_id": g.check_id, "reason": g.reason} for g in r.regressions],
          "errors": [{"rig": e.rig, "run_id": e.run_id, "error": e.error} for e in r.errors],
          "files": {k: str(v) for k, v in result.paths.items()}, "timings_s": result.timings_s, "exit": code},
         as_json, text)
    return code
