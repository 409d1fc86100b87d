"""Nightly validation reports: validate new and stale runs (cached verdicts reused, local
process pool by default), and publish one self-contained HTML page per night, with the
same content as JSON and JUnit XML, listed in the catalog.

    result = run_nightly(services, NightlyOptions(workers=2))
    result.regression, result.paths["html"]
"""

# imports in ~6 ms: `distributed` itself (~1 s) is imported only when a Dask executor connects
from mrlab.report.content import Report, RunEntry, Trend
from mrlab.report.dask_executor import DaskValidationExecutor
from mrlab.report.executor import (
                                   InProcessExecutor,
                                   Outcome,
                                   ProcessPoolValidationExecutor,
                                   ValidationExecutor,
                                   make_executor,
)
from mrlab.report.metrics import KEY_METRICS, KeyMetric
from mrlab.report.nightly import (
                                   NightlyOptions,
                                   NightlyResult,
                                   get_report,
                                   list_reports,
                                   parse_date,
                                   report_file,
                                   report_summary,
                                   run_nightly,
)
from mrlab.report.regress import DriftRule, Regression
from mrlab.report.scheduler import NightlyScheduler
from mrlab.store.catalog import report_tables  # noqa: F401  (registers the reports table)

__all__ = [
    "DaskValidationExecutor", "DriftRule", "InProcessExecutor", "KEY_METRICS", "KeyMetric", "NightlyOptions", "NightlyResult",
    "NightlyScheduler", "Outcome", "ProcessPoolValidationExecutor", "Regression", "Report", "RunEntry", "Trend",
    "ValidationExecutor", "get_report", "list_reports", "make_executor", "parse_date", "report_file",
    "report_summary", "run_nightly",
]
