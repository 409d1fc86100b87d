"""Replay of runs in Rerun: dashboards per experiment kind, columnar .rrd export, a
cache keyed by run and blueprint version, and the offline web viewer page.

    export_rrd(run, out_path, kind=, recording_id=, blueprint_version=) -> Path
    export_run_file(mcap_path, out_path, kind=, recording_id=, verdicts_path=) -> Path  (block by block)
    export_comparison([(label, run or mcap_path), ...], out_path, kind) -> Path
    cached_rrd(run_id, mcap_path, kind, cache_dir) -> Path
    blueprint_for(kind) -> rrb.Blueprint;  blueprint_rbl(kind, out_path) -> Path
    viewer_page(rrd_url) -> str;  viewer_assets_dir() -> Path
"""

from mrlab.replay.blueprints import BLUEPRINT_VERSION, blueprint_for, blueprint_rbl, write_dashboards
from mrlab.replay.cache import cached_rrd
from mrlab.replay.export import ExportOptions, export_comparison, export_rrd, export_run_file, log_blocks, log_run
from mrlab.replay.viewer import viewer_assets_dir, viewer_page

__all__ = [
    "BLUEPRINT_VERSION",
    "ExportOptions",
    "blueprint_for",
    "blueprint_rbl",
    "cached_rrd",
    "export_comparison",
    "export_rrd",
    "export_run_file",
    "log_blocks",
    "log_run",
    "viewer_assets_dir",
    "viewer_page",
    "write_dashboards",
]
