"""`mrlab session run` as an operator runs it: its own process, settings from MRLAB_*; the
finished session is a validated run in the catalog (`mrlab runs ls`, the Services API);
a failed session exits non-zero; a session killed with -9 is recovered and catalogued
when the service (or the next `mrlab session run`) starts."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mrlab.services import Services
from mrlab.settings import get_settings

FAKE = Path(__file__).resolve().parents[1] / "devices" / "fake_device.py"


def cli_env(data: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MRLAB_")}
    env.update(MRLAB_DATA_DIR=str(data), PYTHONUNBUFFERED="1")
    return env


def mrlab(data: Path, *argv: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mrlab.cli.main", *argv], env=cli_env(data), capture_output=True,
                          text=True, timeout=timeout_s)  # fmt: skip


def start_cli(data: Path, *argv: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "mrlab.cli.main", "session", "run", *argv], env=cli_env(data),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip


def read_until(proc: subprocess.Popen, pattern: str, timeout_s: float = 60.0) -> list[str]:
    lines: list[str] = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if re.search(pattern, line):
            return lines
    raise AssertionError(f"no line matching {pattern!r} in {lines!r}; stderr {proc.stderr.read() if proc.poll() is not None else ''}")


def runs(data: Path) -> list[dict]:
    out = mrlab(data, "runs", "ls", "--json")
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def services(data: Path) -> Services:
    return Services(get_settings(data_dir=data))


def test_cli_session_becomes_a_validated_run_in_the_catalog(tmp_path):
    data = tmp_path / "data"
    out = mrlab(data, "session", "run", "--adapter", "sim", "--protocol", "staircase", "--duration", "1.5")
    assert out.returncode in (0, 5), out.stdout + out.stderr
    sid = re.search(r"^session (\S+): sim \(simulated\), mode manual, protocol staircase", out.stdout, re.M).group(1)
    assert "stopped (duration reached)" in out.stdout
    run_id = re.search(r"^run (run_\w+) ", out.stdout, re.M).group(1)
    verdict = re.search(r"^verdict (PASS|FAIL|INCONCLUSIVE) under spec (\S+) \(kind staircase", out.stdout, re.M)
    assert verdict, out.stdout
    # exit 5 exactly when the run failed validation (a loaded machine's jitter can fail it)
    assert (out.returncode == 5) == (verdict.group(1) == "FAIL")
    [run] = runs(data)
    assert run["id"] == run_id and run["source"] == "session" and run["kind"] == "staircase"
    assert run["simulated"] is True and run["rig"] == "sim" and not run["recovered"]
    assert run["verdict"] == verdict.group(1).lower()
    assert run["metadata"]["session_id"] == sid and run["metadata"]["status"] == "stopped"
    svc = services(data)
    try:
        v = svc.validator.validate(run_id)
        assert v.cached and v.status == verdict.group(1).lower()  # validated when it was catalogued
        assert svc.run_of_session(sid) == run_id
        assert svc.store.local(svc.store.key_of(svc.store.run_path(run_id))).exists()
    finally:
        svc.shutdown()
    assert not list((data / "runs" / "sessions").glob("*.mcap*"))  # the file moved into the store


def test_cli_session_that_fails_exits_nonzero_and_is_still_catalogued(tmp_path):
    data = tmp_path / "data"
    rig = subprocess.Popen([sys.executable, str(FAKE), "udp", "--rate-hz", "1000"], stdout=subprocess.PIPE, text=True)
    try:
        port = int(rig.stdout.readline())
        proc = start_cli(data, "--adapter", f"udp:127.0.0.1:{port}", "--duration", "30")
        read_until(proc, r"^session \S+: udp:127.0.0.1:\d+ \(hardware\)")
        time.sleep(0.5)
        rig.kill()  # the rig stops answering mid-session
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        rig.kill()
        rig.wait(5)
    assert proc.returncode == 1, stdout + stderr
    assert "failed (device fault" in stdout
    [run] = runs(data)
    assert run["metadata"]["status"] == "failed" and run["simulated"] is False
    assert re.search(rf"^run {run['id']} ", stdout, re.M)


def kill_mid_session(data: Path) -> str:
    """Start a 60 s session, SIGKILL it once it has run ~2 s; the session id."""
    proc = start_cli(data, "--adapter", "sim", "--duration", "60", "--operator", "kill-test")
    try:
        sid = read_until(proc, r"^session ")[-1].split()[1].rstrip(":")
        read_until(proc, r"^  t = ")  # progress: the loop has run ~2 s, flushed every 0.5 s
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
    assert (data / "runs" / "sessions" / f"{sid}.mcap.partial").exists()
    assert runs(data) == []  # nothing catalogued yet
    return sid


def test_killed_cli_session_is_recovered_and_catalogued_when_the_service_starts(tmp_path):
    data = tmp_path / "data"
    sid = kill_mid_session(data)
    svc = services(data)
    try:
        report = svc.startup()
        [run_id] = report.recovered_sessions
        assert svc.run_of_session(sid) == run_id
    finally:
        svc.shutdown()
    [run] = runs(data)
    assert run["id"] == run_id and run["recovered"] is True and run["operator"] == "kill-test"
    assert run["verdict"] in ("pass", "fail", "inconclusive")  # validated
    assert run["duration_s"] > 1.0  # up to the last flush before the kill
    assert not (data / "runs" / "sessions" / f"{sid}.mcap.partial").exists()
    log = [json.loads(x) for x in (data / "recovery.log").read_text().splitlines()]
    assert any(e["event"] == "recovered_session" and e["run"] == run_id for e in log)


def test_killed_cli_session_is_recovered_by_the_next_cli_session(tmp_path):
    data = tmp_path / "data"
    sid = kill_mid_session(data)
    out = mrlab(data, "session", "run", "--adapter", "sim", "--duration", "0.5", "--json")
    assert out.returncode in (0, 5), out.stdout + out.stderr
    recovered = re.search(rf"^recovered unfinished session {sid} -> run (run_\w+)", out.stderr, re.M).group(1)
    by_id = {r["id"]: r for r in runs(data)}
    assert len(by_id) == 2 and by_id[recovered]["recovered"] is True
    assert by_id[recovered]["metadata"]["session_id"] == sid
    doc = json.loads(out.stdout)  # with --json stdout holds only the JSON; progress lines go to stderr
    assert doc["run_id"] in by_id and not by_id[doc["run_id"]]["recovered"]
    assert doc["validation"]["run_id"] == doc["run_id"] and doc["problem"] is None


def test_service_start_leaves_a_running_cli_session_alone(tmp_path):
    """`mrlab serve` starting while `mrlab session run` records on the same data folder:
    the live partial file is locked, so it is not recovered (and cut) as an orphan."""
    data = tmp_path / "data"
    proc = start_cli(data, "--adapter", "sim", "--duration", "3")
    try:
        sid = read_until(proc, r"^session ")[-1].split()[1].rstrip(":")
        time.sleep(0.5)
        svc = services(data)
        try:
            assert svc.startup().recovered_sessions == []
        finally:
            svc.shutdown()
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
    assert proc.returncode in (0, 5), stdout + stderr
    [run] = runs(data)
    assert run["metadata"]["session_id"] == sid and not run["recovered"]
    assert run["metadata"]["stop_reason"] == "duration reached"


@pytest.mark.parametrize("argv, message, code", [
    ((), "--duration is needed without --protocol", 2),  # usage
    (("--protocol", "nope"), "unknown protocol 'nope'", 4),  # bad input
    (("--duration", "1", "--meta", "rig"), "expected KEY=VALUE", 2),
])  # fmt: skip
def test_cli_bad_requests_exit_with_a_message(tmp_path, argv, message, code):
    out = mrlab(tmp_path / "data", "session", "run", *argv)
    assert out.returncode == code and message in out.stderr, out.stderr
