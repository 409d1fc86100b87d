"""`mrlab fit RUN` (the rig's digital twin: parameters with 95 % intervals, a linked
twin run) and `mrlab reproduce` (the paper's figures on Monte Carlo draws, HTML + JSON)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from mrlab.cli.common import emit, json_option, note

if TYPE_CHECKING:  # the service and the twin's fit load when a command runs, not at `mrlab --help`
    from mrlab.services.twins import TwinFit


def _write_rrd(real_id: str, twin_id: str, path: Path) -> None:
    from mrlab.kinds import KINDS  # deferred: start-up of mrlab twin (issue 19)
    from mrlab.services import Services  # deferred: start-up of mrlab twin (issue 19)
    from mrlab.services.twins import export_twin_rrd  # deferred: start-up of mrlab twin (issue 19)
    from mrlab.settings import get_settings  # deferred: start-up of mrlab twin (issue 19)
    from mrlab.store.catalog.runs import get_run  # deferred: start-up of mrlab twin (issue 19)
    from mrlab.store.runfile import load_run  # deferred: start-up of mrlab twin (issue 19)

    svc = Services(get_settings())
    try:
        with svc.catalog.session() as s:
            real_row, twin_row = get_run(s, real_id), get_run(s, twin_id)
            kind = real_row.kind if real_row.kind in KINDS else "free"
            real, twin = load_run(svc.store.local(real_row.mcap_path)), load_run(svc.store.local(twin_row.mcap_path))
    finally:
        svc.shutdown()
    export_twin_rrd(real, twin, path, kind)


def _lines(out: TwinFit, f: dict[str, Any], rrd: Path | None) -> list[str]:
    """The text of `mrlab fit`: `f` is the fit as JSON (`TwinFit.to_dict`), non-finite as None."""
    rows = [f"twin of {out.run_id}: run {out.twin_run_id} ({f['iterations']} iterations, "
            f"{f['evaluations']} simulations, {out.seconds:.1f} s; {f['message']})"]
    for e in f["estimates"]:
        if e["value"] is None or not e["identifiable"]:
            rows.append(f"  {e['name']:32s} unidentifiable: {e['reason']}")
        else:
            nom = "" if e["nominal"] is None else f"  (nominal {e['nominal']:.5g})"
            rows.append(f"  {e['name']:32s} {e['value']:.5g} {e['unit']}  95 % [{e['lo']:.5g}, {e['hi']:.5g}]{nom}")
    if rrd is not None:
        rows.append(f"wrote {rrd}")
    return rows


@click.command("fit")
@click.argument("run")
@click.option("--workers", type=click.IntRange(1, 64), default=2, show_default=True,
              help="Processes for the finite-difference simulations.")
@click.option("--rrd", type=click.Path(path_type=Path, dir_okay=False), default=None,
              help="Also write a Rerun recording of the real run, its twin and their difference.")
@json_option
def fit(run: str, workers: int, rrd: Path | None, as_json: bool) -> int:
    """Fit the simulator's physical parameters to a run (the rig's digital twin)."""
    from mrlab.services import Services  # deferred: start-up of mrlab twin (issue 19)
    from mrlab.services.twins import fit_and_store  # deferred: start-up of mrlab twin (issue 19)
    from mrlab.settings import get_settings  # deferred: start-up of mrlab twin (issue 19)

    svc = Services(get_settings())
    try:
        out = fit_and_store(svc.catalog, svc.store, run, workers=workers,
                            post_ingest=svc.post_ingest)
    finally:
        svc.shutdown()
    shown = out.to_dict()
    if rrd is not None:
        _write_rrd(out.run_id, out.twin_run_id, rrd)
        shown["rrd"] = str(rrd)
    emit(shown, as_json, lambda: _lines(out, shown["fit"], rrd))
    return 0


@click.command("reproduce")
@click.option("--draws", type=int, default=3, show_default=True, help="Monte Carlo draws of the parameters (1-20).")
@click.option("--lengths-ft", default="", help="Comma-separated, among 15,30,40,45 (default: all).")
@click.option("--protocols", default="", help="Comma-separated protocol names (default: all).")
@click.option("--seed", type=click.IntRange(0, 2**32 - 1), default=0, show_default=True, help="Seed of the draws and the runs.")
@click.option("--workers", type=click.IntRange(1, 64), default=2, show_default=True, help="Processes running the simulations.")
@click.option("--out", type=click.Path(path_type=Path, file_okay=False), default=Path("reproduction"),
              show_default=True, help="Folder for reproduction.html and reproduction.json.")
@json_option
def reproduce(draws: int, lengths_ft: str, protocols: str, seed: int, workers: int, out: Path, as_json: bool) -> int:
    """Reproduce the paper's figures on the simulator: HTML and JSON report."""
    from mrlab.reproduce import render_html  # deferred: start-up of mrlab twin (issue 19)
    from mrlab.reproduce import reproduce as run_reproduction  # deferred: start-up of mrlab twin (issue 19)
    from mrlab.services.reproductions import check_request  # deferred: start-up of mrlab twin (issue 19)

    try:
        lengths = [float(x) for x in lengths_ft.split(",") if x.strip()] or None
    except ValueError:
        raise click.BadParameter(f"not a list of numbers: {lengths_ft!r}", param_hint="--lengths-ft") from None
    req = check_request(draws, lengths, [p for p in protocols.split(",") if p] or None)

    def progress(i: int, n: int) -> None:
        note(f"{i}/{n} runs")

    rep = run_reproduction(n_draws=req["n_draws"], lengths_ft=tuple(req["lengths_ft"]),
                           protocols=tuple(req["protocols"]), seed=seed, workers=workers, progress=progress)
    out.mkdir(parents=True, exist_ok=True)
    (out / "reproduction.json").write_text(json.dumps(rep, indent=1, allow_nan=False))
    (out / "reproduction.html").write_text(render_html(rep))
    res = {"out": str(out), "summary": rep["summary"], "timing": rep["timing"], "errors": len(rep["errors"])}
    emit(res, as_json, lambda: [f"wrote {out}/reproduction.html and .json: {rep['n_runs']} runs in "
                                f"{rep['timing']['wall_s']:.0f} s; agreement {rep['summary']}"])
    return 0
