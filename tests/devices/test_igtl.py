"""OpenIGTLink needle pose input against a pyigtl server on loopback."""

from __future__ import annotations

import math
import socket
import time

import numpy as np
import pyigtl
import pytest

from mrlab.devices.igtl import IgtlPoseInput, pose_signals
from mrlab.errors import DeviceFault


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_pose_signals_known_angles():
    # R = Rz(a) Rx(b): R12 = -sin a cos b, R22 = cos a cos b -> theta = a;
    # R13 = sin a sin b, R23 = -cos a sin b, R33 = cos b -> phi = b (for 0 < b < pi).
    a, b = 0.3, 0.5
    sig = pose_signals(rot_z(a) @ rot_x(b))
    assert sig["imu_theta"] == pytest.approx(a, abs=1e-12)
    assert sig["imu_phi"] == pytest.approx(b, abs=1e-12)
    q = np.array([sig[k] for k in ("imu_qw", "imu_qx", "imu_qy", "imu_qz")])
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-12)
    # identity: theta = phi = 0, q = (1, 0, 0, 0)
    ident = pose_signals(np.eye(4))
    assert (ident["imu_theta"], ident["imu_phi"], ident["imu_qw"]) == (0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="matrix"):
        pose_signals(np.eye(2))


def test_igtl_input_receives_transforms_from_a_server():
    port = free_port()
    server = pyigtl.OpenIGTLinkServer(port=port, local_server=True)
    try:
        inp = IgtlPoseInput("127.0.0.1", port, device_name="Needle", connect_timeout_s=5.0)
        inp.start()
        assert inp.poll(0.0) is None  # nothing sent yet
        deadline = time.monotonic() + 5.0
        while not server.is_connected() and time.monotonic() < deadline:
            time.sleep(0.01)
        m = np.eye(4)
        m[:3, :3] = rot_z(-0.2) @ rot_x(0.4)
        m[:3, 3] = (1.0, 2.0, 3.0)
        server.send_message(pyigtl.TransformMessage(m, device_name="Needle"), wait=True)
        got = None
        while got is None and time.monotonic() < deadline:
            got = inp.poll(1.0)
            time.sleep(0.005)
        assert got is not None
        # TRANSFORM carries float32: angles agree to ~1e-7 rad
        assert got["imu_theta"] == pytest.approx(-0.2, abs=1e-6)
        assert got["imu_phi"] == pytest.approx(0.4, abs=1e-6)
        assert inp.poll(1.1) is None  # each pose is delivered once
        server.send_message(pyigtl.TransformMessage(m, device_name="Other"), wait=True)
        time.sleep(0.1)
        assert inp.poll(1.2) is None  # other device names are not the needle
        inp.close()
    finally:
        server.stop()


def test_igtl_input_faults_without_a_server():
    inp = IgtlPoseInput("127.0.0.1", free_port(), connect_timeout_s=0.2)
    with pytest.raises(DeviceFault, match="no OpenIGTLink server"):
        inp.start()
