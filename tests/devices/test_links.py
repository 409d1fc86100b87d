"""Serial (real pty) and UDP (loopback) adapters against a fake device process."""

from __future__ import annotations

import socket
import time

import pytest

from mrlab.devices.port import DeviceCommand, State
from mrlab.devices.serial_link import SerialAdapter
from mrlab.devices.udp_link import UdpAdapter
from mrlab.errors import DeviceFault


def drive(adapter, cmd: DeviceCommand, seconds: float, dt: float = 0.002) -> dict:
    """Run the cyclic exchange in wall time (the fake device runs in wall time)."""
    t0 = time.monotonic()
    sample = {}
    while (now := time.monotonic() - t0) < seconds:
        sample = adapter.read(now, dt)
        adapter.write(now, dt, cmd)
        time.sleep(dt)
    return sample


@pytest.mark.parametrize("link", ["serial", "udp"])
def test_adapter_commands_the_fake_rig_and_reads_its_response(fake_device, link):
    where = fake_device(link)
    adapter = SerialAdapter(where) if link == "serial" else UdpAdapter("127.0.0.1", int(where))
    adapter.configure()
    adapter.activate(0.0)
    assert adapter.state is State.ACTIVE and adapter.device_rate_hz == 500.0
    # 0.6 s = 12 slave time constants after ~0.1 s of motor lag: the slave sits within
    # 1e-5 m of a 10 mm setpoint (exp(-10) * 10 mm ~ 0.5 um); 1e-4 m leaves room for jitter.
    s = drive(adapter, DeviceCommand(q1_m=0.010, q2_m=-0.005, z_m=0.002), 0.6)
    assert s["slave_q1"] == pytest.approx(0.010, abs=1e-4)
    assert s["slave_q2"] == pytest.approx(-0.005, abs=1e-4)
    assert s["motor_z"] == pytest.approx(0.002, abs=1e-4)
    assert adapter.stats.frames_rx > 150  # 500 Hz for 0.6 s, allowing start-up
    assert adapter.stats.crc_errors == 0
    # pressure loop on q1 at 0 gauge: the line relaxes to 0 (the motor follows the slave)
    s = drive(adapter, DeviceCommand(q1_m=0.02, pressure_loop=0b001, line1_pa=0.0), 0.4)
    assert abs(s["line1"]) < 50.0  # 2e6 Pa/m * 25 um
    adapter.deactivate()
    adapter.shutdown()
    assert adapter.state is State.FINALIZED


def test_serial_adapter_survives_corrupted_frames(fake_device):
    adapter = SerialAdapter(fake_device("serial", "--corrupt-every", "7"))
    adapter.configure()
    adapter.activate(0.0)
    s = drive(adapter, DeviceCommand(q1_m=0.004), 0.6)
    assert s["slave_q1"] == pytest.approx(0.004, abs=1e-4)
    assert adapter.stats.crc_errors > 10  # about 1 in 7 of ~300 frames
    assert adapter.stats.seq_gaps > 10  # each dropped frame is a gap in the sequence
    adapter.shutdown()


def test_udp_adapter_faults_when_nothing_answers():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))  # a port that exists but never answers
    adapter = UdpAdapter("127.0.0.1", sock.getsockname()[1], activate_timeout_s=0.2)
    adapter.configure()
    with pytest.raises(DeviceFault, match="no HELLO_ACK"):
        adapter.activate(0.0)
    assert adapter.state is State.ERROR
    adapter.shutdown()
    sock.close()


def test_serial_adapter_faults_on_a_missing_port():
    adapter = SerialAdapter("/dev/does-not-exist-mrlab")
    with pytest.raises(DeviceFault, match="open failed") as info:
        adapter.configure()
    assert info.value.__cause__ is not None  # the vendor error is kept as the cause


def test_stale_stream_is_a_fault(fake_device):
    where = fake_device("udp")
    adapter = UdpAdapter("127.0.0.1", int(where), stale_after_s=0.05)
    adapter.configure()
    adapter.activate(0.0)
    drive(adapter, DeviceCommand(), 0.1)
    adapter._on_deactivate()  # BYE: the device stops streaming
    time.sleep(0.1)
    with pytest.raises(DeviceFault, match="no sample"):
        for k in range(20):  # the first read drains frames queued before the BYE
            adapter.read(10.0 + 0.01 * k, 0.01)
    adapter.shutdown()
