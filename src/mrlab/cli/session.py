"""`mrlab session run`: a live session from the command line through the same service as
the API (`mrlab.services.Services`, settings from MRLAB_* / the config file): it prints its
progress and loop figures; when it ends the file becomes a run in the catalog and is
validated, and the run id and the verdict summary are printed.

Exit status (`mrlab.cli.exits`): 0 the session ended (stopped, or e-stopped) and its run
did not fail validation; 5 the run's verdict is 'fail'; 1 the session failed (device
fault, error) or its run could not be catalogued or validated; 2 a bad command line; 4 a
request the session refused."""

from __future__ import annotations

import contextlib
import json
import signal
import threading
from pathlib import Path
from types import SimpleNamespace

import click

from mrlab.cli import exits
from mrlab.cli.common import json_option
from mrlab.constants import DEFAULT_RATE_HZ

EXIT_OK, EXIT_FAILED, EXIT_VERDICT_FAIL = exits.OK, exits.ERROR, exits.SPEC_FAILED


@click.group("session")
def session() -> None:
    """Live sessions on a rig or the simulator."""


@session.command("run", epilog="Exit status: 0 ended and validated (not 'fail'), 5 validation verdict 'fail', "
                               "1 session failed or not catalogued/validated, 2 bad command line, 4 refused request.")
@click.option("--adapter", default="sim", show_default=True, help="sim | serial:PORT[@BAUD] | udp:HOST:PORT")
@click.option("--protocol", default=None, help="Protocol name (mrlab.protocols); omit for a hold session.")
@click.option("--mode", default=None, type=click.Choice(["manual", "digital", "hybrid", "collaborative"]),
              help="Default: the protocol's own mode.")
@click.option("--sources", default=None, help="hybrid: q1=motor,q2=human,z=human")
@click.option("--duration", type=float, default=None, help="Seconds (default: the protocol's duration).")
@click.option("--rate-hz", type=float, default=DEFAULT_RATE_HZ, show_default=True, help="Control loop rate.")
@click.option("--tubing-ft", type=float, default=None, help="Tubing length in ft (G4: 15-45).")
@click.option("--allow-sim-fallback", is_flag=True, help="Fall back to the simulator when the rig does not answer.")
@click.option("--realtime", type=int, default=None, metavar="PRIO", help="SCHED_FIFO priority of the loop (default 40 when permitted; 0: normal scheduling).")
@click.option("--rerun", default=None, help="Stream to a Rerun viewer at this gRPC URL.")
@click.option("--operator", default=None, help="Operator name recorded with the run.")
@click.option("--meta", multiple=True, metavar="KEY=VALUE",
              help="Run metadata (rig, tags, notes, baseline_run, ...); repeatable.")
@click.option("--data-dir", type=click.Path(path_type=Path, file_okay=False), default=None,
              help="Default: settings data_dir (MRLAB_DATA_DIR).")
@json_option
def run(**params) -> int:
    """Run one session to its end (Ctrl-C stops it cleanly, a second Ctrl-C is an e-stop);
    the finished file becomes a run in the catalog and is validated."""
    return run_cmd(SimpleNamespace(**{("json" if k == "as_json" else k): v for k, v in params.items()}))


def build_request(args):
    from mrlab.session.messages import ModeSpec, SessionRequest  # deferred: start-up of mrlab session (issue 19)
    from mrlab.units import FT_M  # deferred: start-up of mrlab session (issue 19)

    if args.protocol is None and args.duration is None:
        raise click.UsageError("--duration is needed without --protocol")
    mode = None
    if args.mode:
        sources = None
        if args.sources:
            try:
                sources = dict(kv.split("=", 1) for kv in args.sources.split(","))
            except ValueError:
                raise ValueError(f"--sources {args.sources!r}: expected q1=motor,q2=human,z=human") from None
        mode = ModeSpec(mode=args.mode, sources=sources)
    metadata = {}
    for kv in args.meta:
        key, sep, value = kv.partition("=")
        if not sep or not key:
            raise click.UsageError(f"--meta {kv!r}: expected KEY=VALUE")
        metadata[key] = value
    fields = dict(adapter=args.adapter, protocol=args.protocol, mode=mode, duration_s=args.duration,
                  rate_hz=args.rate_hz, allow_sim_fallback=args.allow_sim_fallback, rerun_url=args.rerun,
                  realtime_priority=args.realtime, operator=args.operator, metadata=metadata)  # fmt: skip
    if args.tubing_ft is not None:
        fields["tubing_length_m"] = args.tubing_ft * FT_M
    return SessionRequest(**fields)


def run_cmd(args) -> int:
    from pydantic import ValidationError  # deferred: start-up time (issue 19), loads pydantic only when used

    from mrlab.services import Services  # deferred: start-up of mrlab session (issue 19)
    from mrlab.settings import get_settings  # deferred: start-up of mrlab session (issue 19)

    try:
        request = build_request(args)
    except ValidationError as exc:
        err = exc.errors()[0]
        raise ValueError(f"{'.'.join(map(str, err['loc'])) or 'request'}: {err['msg']}") from None
    from mrlab.session.helpers_rt import helpers_fifo, normal  # deferred: start-up of mrlab session (issue 19)

    settings = get_settings(data_dir=args.data_dir) if args.data_dir is not None else get_settings()
    from mrlab.session.realtime import (  # deferred: start-up of mrlab session (issue 19)
        RtOptions,
        affinity,
        keep_off,
        loop_cpu,
        set_affinity,
    )

    args.helpers_rt = helpers_fifo(request.realtime_priority)  # before any thread of the session starts
    mask = affinity()
    if request.realtime_priority != 0 and RtOptions.parse(settings.session_rt).affinity:
        keep_off(loop_cpu())  # this thread and those it starts off the loop's core
    try:
        svc = Services(settings)
        try:
            return _run(svc, request, args)
        finally:
            svc.shutdown()
    finally:
        normal()
        if mask:
            set_affinity(mask)


def _say(args, text: str) -> None:
    """A progress line: stdout, or stderr with --json (stdout then holds only the JSON)."""
    click.echo(text, err=bool(args.json))


def _recover(svc, args) -> None:
    """Files of sessions a killed process left: recovered and catalogued (as the service
    does at start-up), before this session starts."""
    for session_id, run_id in svc.recover_sessions(by="mrlab session run"):
        _say(args, f"recovered unfinished session {session_id} -> run {run_id}")


def _run(svc, request, args) -> int:
    from mrlab.errors import Conflict, MrlabError  # deferred: start-up of mrlab session (issue 19)

    manager = svc.sessions
    _recover(svc, args)
    outcome: dict = {}
    catalogued = threading.Event()

    def on_finished(sid: str, path: Path, meta: dict[str, str]) -> None:
        try:
            outcome["run_id"] = svc.catalogue_session(sid, path, meta)
        except Exception as exc:  # reported below; the file stays where it is
            outcome["error"] = f"{type(exc).__name__}: {exc}"
            outcome["path"] = str(path)
        finally:
            catalogued.set()

    manager.on_finished = on_finished
    info = manager.start(request)
    _say(args, f"session {info.id}: {info.adapter} ({'simulated' if info.simulated else 'hardware'}), "
          f"mode {info.mode.mode}, protocol {info.protocol}, {info.duration_s} s")  # fmt: skip
    if info.fallback_reason:
        _say(args, f"  fallback: {info.fallback_reason}")
    interrupts = []

    def on_sigint(*_a) -> None:
        interrupts.append(1)
        try:
            if len(interrupts) == 1:
                _say(args, "  stopping (Ctrl-C again: emergency stop)")
                manager.stop(info.id, wait_s=None)
            else:
                manager.estop(info.id, wait_s=None)
        except Conflict:
            pass  # already ending

    previous = signal.signal(signal.SIGINT, on_sigint)
    try:
        # This process is the operator's client: while it is alive and its main thread
        # runs, it beats the watchdog (a hung CLI makes the session hold, as a lost socket does).
        n = 0
        while not manager.join(info.id, 0.25):
            with contextlib.suppress(Conflict):
                manager.heartbeat(info.id)
            n += 1
            cur = manager.get(info.id)
            if cur.status in ("stopped", "estopped", "failed") or n % 8:
                continue  # finishing (the file, the catalog, the validation), or not time to print
            _say(args, f"  t = {cur.elapsed_s:7.2f} s  late p99 {cur.loop.late_p99_s * 1e3:.3f} ms  "
                  f"overruns {cur.loop.overruns}  events {cur.events}")  # fmt: skip
    finally:
        signal.signal(signal.SIGINT, previous)
        from mrlab.session.helpers_rt import normal  # deferred: start-up of mrlab session (issue 19)

        normal()  # the post-session work (catalogue, validation) at normal priority
    cur = manager.get(info.id)
    sched = manager.scheduling(info.id) or "normal scheduling (realtime priority 0)"
    if getattr(args, "helpers_rt", None):
        sched += f"; {args.helpers_rt}"
    if "SCHED_FIFO priority" not in sched or "refused" in sched:
        sched += ": the loop shares the CPU with everything else; expect ms-scale lateness on a loaded machine"
    _say(args, f"scheduling: {sched}")
    _say(args, f"{cur.status} ({cur.stop_reason}); loop late p50 {cur.loop.late_p50_s * 1e6:.1f} us, "
          f"p99 {cur.loop.late_p99_s * 1e6:.1f} us, max {cur.loop.late_max_s * 1e6:.1f} us, "
          f"overruns {cur.loop.overruns}, skipped {cur.loop.skipped}")  # fmt: skip
    run_id = outcome.get("run_id")
    validation = None
    problem = None
    if not catalogued.is_set():
        problem = "the recording could not be finished (see the log); its partial file, if any, is recovered at the next start"
    elif run_id is None:
        problem = f"cataloguing failed ({outcome.get('error')}); the file stays at {outcome.get('path')}"
    else:
        try:  # cached when the service validated it on cataloguing (auto_validate)
            validation = svc.validator.validate(run_id, spec_version=svc.settings.spec_version).to_json()
        except MrlabError as exc:
            problem = f"run {run_id}: validation failed: {exc}"
    if args.json:
        click.echo(json.dumps({"session": cur.model_dump(mode="json"), "scheduling": sched, "run_id": run_id, "validation": validation,
                               "problem": problem}, indent=1))  # fmt: skip
    if run_id is not None:
        _say(args, f"run {run_id} ({svc.store.key_of(svc.store.run_path(run_id))})")
    if validation is not None and run_id is not None:  # a validation is always of a run
        _print_verdicts(args, run_id, validation)
    if problem:
        click.echo(f"mrlab: {problem}", err=True)
    if cur.status == "failed" or problem:
        return EXIT_FAILED
    return EXIT_VERDICT_FAIL if validation is not None and validation["status"] == "fail" else EXIT_OK


def _print_verdicts(args, run_id: str, v: dict) -> None:
    c = v["counts"]
    how = "recognised" if v["kind_detected"] else "given"
    _say(args, f"verdict {v['status'].upper()} under spec {v['spec_version']} (kind {v['kind']}, {how}): "
          f"{c['pass']} pass, {c['fail']} fail, {c['inconclusive']} inconclusive, "
          f"{c.get('not_applicable', 0)} not applicable")  # fmt: skip
    for r in v["verdicts"]:
        if r["status"] == "pass":
            continue
        val = "-" if r["value"] is None else f"{r['value']:.4g}"
        thr = "-" if r["threshold"] is None else f"{r['threshold']:.4g}"
        _say(args, f"  {r['status']:13} {r['check_id']:44} {val:>10} vs {thr:>10} {r['unit'] or '':4} "
              f"[{','.join(r['spec_ids'])}] {r['reason'] or ''}")  # fmt: skip
