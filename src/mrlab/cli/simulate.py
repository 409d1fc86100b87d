"""`mrlab simulate --protocol chirp --tubing-ft 40 [--seed N] [--out run.mcap]`: run a
protocol on the simulator and store it as a run in the catalog (same schemas and topics
as ingested bench logs, metadata `simulated=true`), validated like any other run."""

from __future__ import annotations

import shutil
from pathlib import Path

import click

from mrlab.cli.common import bars, emit, json_option
from mrlab.constants import DEFAULT_RATE_HZ


class ProtocolChoice(click.Choice):
    """The protocol names, read from `mrlab.protocols` only when a value is checked or
    completed (not when `mrlab --help` lists the commands)."""

    def __init__(self) -> None:
        super().__init__([])

    @property
    def choices(self):
        from mrlab.protocols import PROTOCOLS  # deferred: start-up of mrlab simulate (issue 19)

        return [p.name for p in PROTOCOLS]

    @choices.setter
    def choices(self, _value) -> None:
        pass


def tubing_options(fn):
    """--tubing-ft / --tubing-m, as `simulate` and its variants take them."""
    fn = click.option("--tubing-m", type=float, default=None, help="Line length in m (instead of --tubing-ft).")(fn)
    return click.option("--tubing-ft", type=float, default=None,
                        help="Line length in ft (G4: 15-45; default: the protocol's bench line, 40 ft for "
                             "angulation, 15 ft for insertion).")(fn)


def tubing_length_m(protocol: str, tubing_ft: float | None, tubing_m: float | None) -> float:
    """The line length asked for, in m (the protocol's bench line when neither is given)."""
    from mrlab.units import to_si  # deferred: start-up of mrlab simulate (issue 19)

    if tubing_ft is not None and tubing_m is not None:
        raise click.UsageError("give --tubing-ft or --tubing-m, not both")
    if tubing_ft is not None:
        return float(to_si(tubing_ft, "ft"))
    if tubing_m is not None:
        return tubing_m
    from mrlab.protocols import get_protocol  # deferred: start-up of mrlab simulate (issue 19)

    return get_protocol(protocol).line_length_m  # the bench line of its published figures


@click.command("simulate")
@click.option("--protocol", required=True, type=ProtocolChoice(), help="Protocol to run (mrlab.protocols).")
@tubing_options
@click.option("--seed", type=click.IntRange(0, 2**32 - 1), default=0, show_default=True, help="Noise seed.")
@click.option("--rate-hz", type=float, default=DEFAULT_RATE_HZ, show_default=True, help="Control rate.")
@click.option("--rig", default="sim", show_default=True, help="Rig name recorded with the run.")
@click.option("--tags", default="", help="Comma-separated tags.")
@click.option("--out", type=click.Path(path_type=Path, dir_okay=False), default=None,
              help="Also copy the run's MCAP here.")
@click.option("--monte-carlo", "monte_carlo", type=click.IntRange(0, 10_000), default=0, metavar="N",
              help="Instead of one stored run: N runs on draws of the parameters within their tolerances, each "
                   "figure as a distribution (median, 5-95 %, n); nothing is stored.")
@click.option("--workers", type=click.IntRange(1, 64), default=2, show_default=True, help="Processes for --monte-carlo.")
@json_option
def simulate(protocol: str, tubing_ft, tubing_m, seed: int, rate_hz: float, rig: str, tags: str, out: Path | None,
             monte_carlo: int, workers: int, as_json: bool) -> int:
    """Run a protocol on the simulated robot and store it as a validated run."""
    from mrlab.services import Services  # deferred: start-up of mrlab simulate (issue 19)
    from mrlab.settings import get_settings  # deferred: start-up of mrlab simulate (issue 19)
    from mrlab.store.catalog.runs import get_run  # deferred: start-up of mrlab simulate (issue 19)

    length_m = tubing_length_m(protocol, tubing_ft, tubing_m)
    if monte_carlo:
        return _monte_carlo(protocol, length_m, monte_carlo, seed, workers, as_json)
    svc = Services(get_settings())
    try:
        with bars(protocol):
            sim = svc.simulate(protocol, tubing_length_m=length_m, seed=seed, rate_hz=rate_hz, rig=rig,
                               tags=[t for t in tags.split(",") if t])
        with svc.catalog.session() as s:
            verdict = get_run(s, sim.run_id).verdict  # the automatic validation's, if it ran
        res = {"run_id": sim.run_id, "protocol": protocol, "tubing_length_m": length_m, "seed": seed,
               "duration_s": sim.duration_s or 0.0, "messages": sim.message_count, "verdict": verdict,
               "warnings": list(sim.warnings)}
        if out:
            shutil.copyfile(svc.store.local(svc.store.key_of(sim.path)), out)  # an S3 store may have evicted it
            res["out"] = str(out)
    finally:
        svc.shutdown()
    emit(res, as_json, lambda: [
        f"run {sim.run_id}: {protocol}, {length_m:.3f} m line, seed {seed}, {res['duration_s']:.1f} s, "
        f"{res['messages']} messages, verdict {res['verdict'] or '-'}"] + ([f"wrote {out}"] if out else []))
    return 0


def _monte_carlo(protocol: str, length_m: float, n: int, seed: int, workers: int, as_json: bool) -> int:
    """n draws of the parameters within their tolerances: each figure as a distribution."""
    from mrlab.reproduce.montecarlo import run_tasks, tasks  # deferred: start-up of mrlab simulate (issue 19)
    from mrlab.reproduce.report import summarise  # deferred: start-up of mrlab simulate (issue 19)
    from mrlab.reproduce.sampling import draw, sampled_names  # deferred: start-up of mrlab simulate (issue 19)
    from mrlab.units import FT_M  # deferred: start-up of mrlab simulate (issue 19)

    obs = run_tasks(tasks([protocol], [length_m / FT_M], draw(n, seed), seed), workers=workers)
    dist = summarise(obs)
    names = list(sampled_names())
    errors = [o.error for o in obs if o.error]
    figures = {cid: next(iter(by_len.values())).to_dict() for cid, by_len in sorted(dist.items())}
    res = {"protocol": protocol, "tubing_length_m": length_m, "n": n, "sampled_parameters": names,
           "errors": errors, "figures": figures}

    def fmt(v) -> str:
        return "-" if v is None else f"{v:.4g}"

    emit(res, as_json, lambda: [f"{protocol} at {length_m:.3f} m, {n} draws of {len(names)} "
                                "parameters: figure median [5 %, 95 %] (n)"]
         + [f"  {cid:48s} {fmt(d['median'])} [{fmt(d['p5'])}, {fmt(d['p95'])}] ({d['n']})"
            for cid, d in figures.items()] + [f"  error: {e}" for e in errors])
    return 0
