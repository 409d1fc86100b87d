"""The service surface the API routes use: live stream, fallback to the simulator, a
session on a (fake) rig over UDP, mode changes, the CLI."""

from __future__ import annotations

import asyncio
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mrlab.errors import CommandRefused, DeviceFault
from mrlab.session.messages import Command, ModeSpec, SessionRequest
from mrlab.store.mcap.reader import read_run

from .conftest import sig

FAKE = Path(__file__).resolve().parents[1] / "devices" / "fake_device.py"


def dead_udp_port() -> tuple[socket.socket, int]:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    return s, s.getsockname()[1]


def test_stream_yields_decimated_samples_events_and_an_end(manager):
    info = manager.start(SessionRequest(adapter="sim", duration_s=1.0))

    async def consume():
        msgs = []
        async for m in manager.stream(info.id, rate_hz=20, points_hz=100):
            msgs.append(m)
        return msgs

    msgs = asyncio.run(consume())
    samples = [m for m in msgs if m["type"] == "samples"]
    assert msgs[-1]["type"] == "end" and msgs[-1]["info"]["status"] == "stopped"
    t = np.concatenate([m["t_s"] for m in samples])
    # every 10th cycle: at most 100 points in 1 s, never closer than 10 ms (a loaded
    # machine skips deadlines, so fewer rows and wider gaps are possible)
    assert 50 <= t.size <= 101
    assert np.all(np.diff(t) >= 0.01 - 1e-9)
    names = set(samples[0]["signals"])
    assert {"slave_q1", "line1", "cmd_q1", "ctrl_mode"} <= names
    assert all(len(v) == len(samples[0]["t_s"]) for v in samples[0]["signals"].values())


def test_fallback_to_the_simulator_only_when_allowed(manager):
    sock, port = dead_udp_port()
    try:
        with pytest.raises(DeviceFault, match="no HELLO_ACK"):
            manager.start(SessionRequest(adapter=f"udp:127.0.0.1:{port}", duration_s=0.5))
        info = manager.start(SessionRequest(adapter=f"udp:127.0.0.1:{port}", duration_s=0.5, allow_sim_fallback=True))
        assert info.simulated and "did not answer" in info.fallback_reason
        info = manager.wait(info.id, 10)
        run = read_run(info.mcap_path)
        assert run.metadata["simulated"] == "true" and run.metadata["adapter"] == "sim"
        assert any(e["kind"] == "fallback" for e in run.events)
    finally:
        sock.close()


def test_protocol_runs_on_a_rig_over_udp_the_same_way(manager):
    """Digital mode on the fake rig: the motor master executes the staircase's lead-in."""
    proc = subprocess.Popen([sys.executable, str(FAKE), "udp", "--rate-hz", "1000"], stdout=subprocess.PIPE, text=True)
    try:
        port = int(proc.stdout.readline())
        info = manager.start(SessionRequest(adapter=f"udp:127.0.0.1:{port}", protocol="staircase",
                                            mode=ModeSpec(mode="digital"), duration_s=2.0))  # fmt: skip
        assert not info.simulated
        info = manager.wait(info.id, 20)
        assert info.status == "stopped", info.stop_reason
        run = read_run(info.mcap_path)
        assert run.metadata["simulated"] == "false" and run.metadata["adapter"] == "udp"
        t, cmd = sig(run, "cmd_q1")
        _, motor = sig(run, "motor_q1")
        assert cmd[-1] < -0.005  # lead-in toward -20 mm
        # the fake rig's motor is a 20 ms lag plus the link: within 1.5 mm on a ~10 mm/s ramp
        assert abs(motor[-1] - cmd[-1]) < 1.5e-3
    finally:
        proc.kill()
        proc.wait(5)


def test_rig_that_stops_answering_fails_the_session_but_keeps_the_file(manager):
    proc = subprocess.Popen([sys.executable, str(FAKE), "udp", "--rate-hz", "1000"], stdout=subprocess.PIPE, text=True)
    port = int(proc.stdout.readline())
    info = manager.start(SessionRequest(adapter=f"udp:127.0.0.1:{port}", duration_s=10.0))
    time.sleep(0.5)
    proc.kill()
    proc.wait(5)
    info = manager.wait(info.id, 10)
    assert info.status == "failed" and "no sample" in info.stop_reason
    run = read_run(info.mcap_path)  # finished and readable
    assert run.metadata["status"] == "failed"
    t, _ = sig(run, "motor_q1")
    assert 0.3 < t[-1] < 1.5  # samples up to the fault (stale after 0.2 s)
    assert manager.finished[-1][2]["status"] == "failed"


def test_mode_change_mid_session_is_recorded(manager):
    info = manager.start(SessionRequest(adapter="sim", duration_s=1.0))
    time.sleep(0.3)
    manager.set_mode(info.id, ModeSpec(mode="hybrid", sources={"q1": "human", "q2": "motor", "z": "motor"}))
    with pytest.raises(CommandRefused, match="stroke"):
        manager.command(info.id, Command(q1_m=1.0))
    info = manager.wait(info.id, 10)
    run = read_run(info.mcap_path)
    t, mode = sig(run, "ctrl_mode")
    assert mode[0] == 1 and mode[-1] == 2
    k = int(np.flatnonzero(mode == 2)[0])
    assert 0.05 < t[k] < 0.6  # session t = 0 is when the loop thread starts, just after start()
    assert any(e["kind"] == "mode" and "hybrid" in e["text"] for e in run.events)


def test_cli_session_run(tmp_path, capsys):
    """In process (its own process: test_session_cli.py): the finished session is a run."""
    from mrlab.cli.main import main

    rc = main(["session", "run", "--protocol", "trapezoid", "--duration", "1", "--data-dir", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc in (0, 5), out  # 5: the run failed its specs (mrlab.cli.exits)
    assert "mode manual, protocol trapezoid" in out and "stopped (duration reached)" in out
    run_id = next(line.split()[1] for line in out.splitlines() if line.startswith("run run_"))
    assert read_run(tmp_path / "runs" / f"{run_id}.mcap").metadata["kind"] == "trapezoid"
    assert "verdict " in out


def test_needle_pose_from_openigtlink_overrides_the_imu(manager):
    import math
    import threading

    import pyigtl

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = pyigtl.OpenIGTLinkServer(port=port, local_server=True)
    stop = threading.Event()
    # the scanner's pose: R = Rz(0.3) Rx(0.2) -> theta = atan2(R13, -R23) = 0.3, phi = 0.2
    a, b = 0.3, 0.2
    rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, math.cos(b), -math.sin(b)], [0, math.sin(b), math.cos(b)]])
    pose = np.eye(4)
    pose[:3, :3] = rz @ rx

    def scanner():  # MR-derived pose at ~10 Hz (C3: MR gives 0.5-10 Hz)
        while not stop.wait(0.1):
            if server.is_connected():
                server.send_message(pyigtl.TransformMessage(pose, device_name="Needle"), wait=False)

    th = threading.Thread(target=scanner, daemon=True)
    th.start()
    try:
        info = manager.start(SessionRequest(adapter="sim", duration_s=1.5, igtl=f"127.0.0.1:{port}/Needle"))
        info = manager.wait(info.id, 20)
    finally:
        stop.set()
        th.join(2)
        server.stop()
    run = read_run(info.mcap_path)
    t, theta = sig(run, "imu_theta")
    _, phi = sig(run, "imu_phi")
    late = t > 0.5  # the scanner sends every 0.1 s from the connection on
    assert np.allclose(theta[late], 0.3, atol=1e-6) and np.allclose(phi[late], 0.2, atol=1e-6)  # float32 wire
    _, slave = sig(run, "slave_q1")  # the simulator still runs the rest (its IMU would read ~2.2 rad here)
    assert slave.size == t.size
