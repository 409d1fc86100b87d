"""`mrlab replay RUN_OR_MCAP [--compare OTHER] [--rrd OUT]`: open a run's dashboard in
the native Rerun viewer, or write the .rrd. A run id resolves to the data folder's
`runs/<id>.mcap`; single runs go through the same cache as the REST routes."""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from mrlab.errors import NotFound
from mrlab.kinds import KINDS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="open a run in the Rerun viewer, or write its .rrd")
    p.add_argument("run", metavar="RUN_OR_MCAP", help="run id or path to a run's .mcap")
    p.add_argument("--compare", metavar="OTHER", help="second run (id or .mcap) shown in the same recording")
    p.add_argument("--labels", nargs=2, metavar=("A", "B"), help="labels of the two runs (default: run ids)")
    p.add_argument("--kind", choices=sorted(KINDS), help="dashboard to use (default: the run's metadata, else 'free')")
    p.add_argument("--rrd", type=Path, metavar="OUT", help="write the recording here instead of opening the viewer")
    p.add_argument("--web", action="store_true", help="open Rerun's web viewer in the browser instead of the native one")
    p.set_defaults(func=replay)


def _resolve(ref: str) -> tuple[str, Path]:
    """(run id, MCAP path) of a run id or an .mcap path."""
    path = Path(ref)
    if path.suffix == ".mcap" or path.exists():
        if not path.is_file():
            raise NotFound(f"no MCAP file at {path}")
        run_id = re.sub(r"[^A-Za-z0-9_-]", "_", path.stem)[:64] or "run"
        return run_id, path
    from mrlab.settings import get_settings

    mcap = get_settings().runs_dir / f"{ref}.mcap"
    if not mcap.is_file():
        raise NotFound(f"run {ref!r} is not in the data folder ({mcap} does not exist)")
    return ref, mcap


def _kind(args, mcap: Path) -> str:
    if args.kind:
        return args.kind
    from mrlab.store.mcap.reader import read_summary

    kind = read_summary(mcap).metadata_dict.get("kind", "")
    return kind if kind in KINDS else "free"


def _sidecar(mcap: Path) -> Path | None:
    """The run's verdicts sidecar (`<id>.verdicts.mcap`) if it was validated."""
    from mrlab.store.runfile import verdicts_sidecar

    side = verdicts_sidecar(mcap)
    return side if side.is_file() else None


def replay(args) -> int:
    from mrlab.replay import cached_rrd, export_comparison
    from mrlab.replay.export import export_run_file

    os.environ.setdefault("RERUN_ANALYTICS", "0")
    run_id, mcap = _resolve(args.run)
    kind = _kind(args, mcap)
    if args.compare:
        other_id, other = _resolve(args.compare)
        labels = args.labels or [run_id, other_id if other_id != run_id else other_id + "_b"]
        out = args.rrd or Path(tempfile.mkdtemp(prefix="mrlab-replay-")) / f"{labels[0]}-vs-{labels[1]}.rrd"
        export_comparison([(labels[0], mcap, _sidecar(mcap)), (labels[1], other, _sidecar(other))], out, kind)
    elif args.rrd:
        out = export_run_file(mcap, args.rrd, kind=kind, recording_id=f"run-{run_id}", verdicts_path=_sidecar(mcap))
    else:
        from mrlab.settings import get_settings

        out = cached_rrd(run_id, mcap, kind, get_settings().data_dir / "cache" / "rrd", verdicts_path=_sidecar(mcap))
    if args.rrd:
        print(out)
        return 0
    from mrlab.replay.viewer import rerun_binary

    cmd = [str(rerun_binary()), str(out)] + (["--web-viewer"] if args.web else [])
    print(f"opening {out} ({kind} dashboard)", file=sys.stderr)
    return subprocess.call(cmd)
