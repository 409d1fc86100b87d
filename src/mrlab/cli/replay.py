"""`mrlab replay RUN_OR_MCAP [--compare OTHER] [--rrd OUT]`: open a run's dashboard in
the native Rerun viewer, or write the .rrd. A run id resolves to the data folder's
`runs/<id>.mcap`; single runs go through the same cache as the REST routes."""

from __future__ import annotations

import os
import re
import subprocess
import tempfile
from pathlib import Path

import click

from mrlab.cli.common import emit, json_option, note
from mrlab.errors import NotFound
from mrlab.kinds import KINDS


def _resolve(ref: str) -> tuple[str, Path]:
    """(run id, MCAP path) of a run id or an .mcap path."""
    path = Path(ref)
    if path.suffix == ".mcap" or path.exists():
        if not path.is_file():
            raise NotFound(f"no MCAP file at {path}")
        run_id = re.sub(r"[^A-Za-z0-9_-]", "_", path.stem)[:64] or "run"
        return run_id, path
    from mrlab.settings import get_settings  # deferred: start-up of mrlab replay (issue 19)

    mcap = get_settings().runs_dir / f"{ref}.mcap"
    if not mcap.is_file():
        raise NotFound(f"run {ref!r} is not in the data folder ({mcap} does not exist)")
    return ref, mcap


def _kind(kind: str | None, mcap: Path) -> str:
    if kind:
        return kind
    from mrlab.store.mcap.reader import read_summary  # deferred: start-up of mrlab replay (issue 19)

    kind = read_summary(mcap).metadata_dict.get("kind", "")
    return kind if kind in KINDS else "free"


def _sidecar(mcap: Path) -> Path | None:
    """The run's verdicts sidecar (`<id>.verdicts.mcap`) if it was validated."""
    from mrlab.store.runfile import verdicts_sidecar  # deferred: start-up of mrlab replay (issue 19)

    side = verdicts_sidecar(mcap)
    return side if side.is_file() else None


@click.command("replay")
@click.argument("run", metavar="RUN_OR_MCAP")
@click.option("--compare", metavar="OTHER", help="Second run (id or .mcap) shown in the same recording.")
@click.option("--labels", nargs=2, metavar="A B", default=None, help="Labels of the two runs (default: run ids).")
@click.option("--kind", type=click.Choice(sorted(KINDS)), help="Dashboard to use (default: the run's metadata, else 'free').")
@click.option("--rrd", type=click.Path(path_type=Path, dir_okay=False), metavar="OUT",
              help="Write the recording here instead of opening the viewer.")
@click.option("--web", is_flag=True, help="Open Rerun's web viewer in the browser instead of the native one.")
@json_option
def replay(run: str, compare: str | None, labels, kind: str | None, rrd: Path | None, web: bool, as_json: bool) -> int:
    """Open RUN_OR_MCAP (a run id, or a run's .mcap) in the Rerun viewer, or write its .rrd."""
    from mrlab.replay import cached_rrd, export_comparison  # deferred: start-up of mrlab replay (issue 19)
    from mrlab.replay.export import export_run_file  # deferred: start-up of mrlab replay (issue 19)

    os.environ.setdefault("RERUN_ANALYTICS", "0")
    run_id, mcap = _resolve(run)
    kind = _kind(kind, mcap)
    if compare:
        other_id, other = _resolve(compare)
        labels = list(labels) if labels else [run_id, other_id if other_id != run_id else other_id + "_b"]
        out = rrd or Path(tempfile.mkdtemp(prefix="mrlab-replay-")) / f"{labels[0]}-vs-{labels[1]}.rrd"
        export_comparison([(labels[0], mcap, _sidecar(mcap)), (labels[1], other, _sidecar(other))], out, kind)
    elif rrd:
        out = export_run_file(mcap, rrd, kind=kind, recording_id=f"run-{run_id}", verdicts_path=_sidecar(mcap))
    else:
        from mrlab.settings import get_settings  # deferred: start-up of mrlab replay (issue 19)

        out = cached_rrd(run_id, mcap, kind, get_settings().data_dir / "cache" / "rrd", verdicts_path=_sidecar(mcap))
    if rrd:
        emit({"run_id": run_id, "kind": kind, "rrd": str(out)}, as_json, lambda: [str(out)])
        return 0
    from mrlab.replay.viewer import rerun_binary  # deferred: start-up of mrlab replay (issue 19)

    cmd = [str(rerun_binary()), str(out)] + (["--web-viewer"] if web else [])
    if as_json:
        emit({"run_id": run_id, "kind": kind, "rrd": str(out), "viewer": cmd[0]}, True)
    note(f"opening {out} ({kind} dashboard)")
    return subprocess.call(cmd)
