"""Needle pose from the scanner side over OpenIGTLink (pyigtl client): a TRANSFORM
message per MR-derived pose, turned into the /needle/imu signals (quaternion, azimuth
theta and elevation phi, as the IMU reports them on the bench)."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import Protocol

import numpy as np

from mrlab.devices.port import SensorInput
from mrlab.errors import DeviceFault

POSE_SIGNALS = ("imu_qw", "imu_qx", "imu_qy", "imu_qz", "imu_theta", "imu_phi")


class _IgtlMessage(Protocol):
    """A pyigtl message as `poll` reads it: `matrix` exists on TRANSFORM messages, the only
    type whose matrix is read (the type is checked first)."""

    matrix: np.ndarray


class _IgtlClient(Protocol):
    """The part of `pyigtl.OpenIGTLinkClient` used here (pyigtl ships no type information)."""

    def is_connected(self) -> bool: ...

    def wait_for_message(self, device_name: str, timeout: float = ...) -> _IgtlMessage | None: ...

    def stop(self) -> None: ...


def pose_signals(matrix: np.ndarray) -> dict[str, float]:
    """Needle orientation signals of a 4x4 (or 3x3) pose: theta = atan2(-R12, R22),
    phi = atan2(sqrt(R13^2 + R23^2), R33) (SPECS: kinematics), and the unit quaternion."""
    m = np.asarray(matrix, dtype=np.float64)
    if m.shape not in ((4, 4), (3, 3)):
        raise ValueError(f"matrix must be 4x4 or 3x3, got shape {m.shape}")
    r = m[:3, :3]
    theta = math.atan2(-r[0, 1], r[1, 1])
    phi = math.atan2(math.hypot(r[0, 2], r[1, 2]), r[2, 2])
    qw, qx, qy, qz = _quaternion(r)
    return {"imu_qw": qw, "imu_qx": qx, "imu_qy": qy, "imu_qz": qz, "imu_theta": theta, "imu_phi": phi}


def _quaternion(r: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (w >= 0) of a rotation matrix (Shepperd's method)."""
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = (0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s)
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = ((r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s)
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = ((r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = ((r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s)
    n = math.sqrt(sum(c * c for c in q))
    sign = -1.0 if q[0] < 0 else 1.0
    return tuple(sign * c / n for c in q)  # type: ignore[return-value]


class IgtlPoseInput(SensorInput):
    """Client of an OpenIGTLink server (the scanner's navigation software) that sends
    TRANSFORM messages named `device_name`. `poll` returns the newest pose once, then
    None until another arrives; `connect_timeout_s` bounds `start`."""

    name = "igtl"
    signals = POSE_SIGNALS

    def __init__(self, host: str = "127.0.0.1", port: int = 18944, *, device_name: str = "Needle",
                 connect_timeout_s: float = 2.0) -> None:  # fmt: skip
        if not 0 < int(port) < 65536:
            raise ValueError(f"port must be 1..65535, got {port}")
        self.host, self.port, self.device_name = host, int(port), device_name
        self.connect_timeout_s = connect_timeout_s
        self._client: _IgtlClient | None = None
        self.received = 0
        self.rejected = 0

    def start(self, now_s: float = 0.0) -> None:
        try:
            import pyigtl  # deferred: optional extra pyigtl

            client: _IgtlClient = pyigtl.OpenIGTLinkClient(host=self.host, port=self.port, start_now=True)
        except Exception as exc:
            raise DeviceFault(f"igtl: cannot start client for {self.host}:{self.port}: {exc}", adapter=self.name) from exc
        self._client = client
        deadline = time.monotonic() + self.connect_timeout_s
        while not client.is_connected():
            if time.monotonic() > deadline:
                self.close()
                raise DeviceFault(
                    f"igtl: no OpenIGTLink server at {self.host}:{self.port} within {self.connect_timeout_s} s",
                    adapter=self.name,
                )
            time.sleep(0.01)

    def poll(self, now_s: float) -> Mapping[str, float] | None:
        if self._client is None:
            raise DeviceFault("igtl: poll before start", adapter=self.name)
        msg = self._client.wait_for_message(self.device_name, timeout=0)
        if msg is None:
            return None
        if getattr(msg, "message_type", getattr(msg, "_message_type", "")) != "TRANSFORM":
            self.rejected += 1
            return None
        try:
            values = pose_signals(msg.matrix)
        except ValueError:
            self.rejected += 1
            return None
        self.received += 1
        return values

    def close(self) -> None:
        if self._client is not None:
            self._client.stop()
            self._client = None
