"""The adapter logic shared by the serial and UDP links: HELLO handshake at activation,
newest-sample reads, one COMMAND frame per write, staleness as a fault. The transport
(subclass) only moves bytes; vendor errors (OSError, SerialException) become DeviceFault
here, at the edge."""

from __future__ import annotations

import abc
import time

from mrlab.devices import framing
from mrlab.devices.framing import Frame, FrameType
from mrlab.devices.port import Capabilities, CommandMode, DeviceAdapter, DeviceCommand, LinkStats, Sample
from mrlab.errors import DeviceFault


class FramedAdapter(DeviceAdapter):
    """A robot behind a framed link. `activate_timeout_s`: how long to wait for the
    HELLO_ACK; `stale_after_s`: how long without a SAMPLE before `read` faults."""

    def __init__(self, *, activate_timeout_s: float = 0.5, stale_after_s: float = 0.2) -> None:
        super().__init__()
        if activate_timeout_s <= 0:
            raise ValueError(f"activate_timeout_s must be > 0, got {activate_timeout_s}")
        if stale_after_s <= 0:
            raise ValueError(f"stale_after_s must be > 0, got {stale_after_s}")
        self.activate_timeout_s = activate_timeout_s
        self.stale_after_s = stale_after_s
        self.stats = LinkStats()
        self.device_rate_hz: float | None = None
        self.device_flags = 0
        self._seq_tx = 0
        self._rx = framing.SeqTracker()
        self._latest: Sample | None = None
        self._latest_at_s: float | None = None
        self._t0 = 0.0

    # transport hooks (the serial and UDP subclasses) ----------------------------------
    @abc.abstractmethod
    def _open(self) -> None:
        """Open the link (port, socket)."""

    @abc.abstractmethod
    def _close(self) -> None:
        """Close the link."""

    @abc.abstractmethod
    def _send(self, data: bytes) -> None:
        """Write one encoded frame."""

    @abc.abstractmethod
    def _receive(self) -> list[Frame]:
        """Every complete frame that has arrived, without blocking."""

    # lifecycle -------------------------------------------------------------------------
    def _on_configure(self) -> None:
        self._guard(self._open, "open")
        self.capabilities = Capabilities(
            command_modes=frozenset({CommandMode.POSITION, CommandMode.PRESSURE}), simulated=False
        )

    def _on_activate(self, now_s: float) -> None:
        # The handshake is the one place an adapter waits on wall time: it happens before
        # the loop starts, and the timeout is the definition of "does not answer".
        deadline = time.monotonic() + self.activate_timeout_s
        next_hello = 0.0
        while time.monotonic() < deadline:
            if time.monotonic() >= next_hello:
                self._frame(FrameType.HELLO, b"")
                next_hello = time.monotonic() + 0.05
            for fr in self._guard(self._receive, "receive"):
                if fr.type is FrameType.HELLO_ACK:
                    self.device_rate_hz = framing.parse_rate(fr.payload)
                    self.capabilities = Capabilities(
                        command_modes=self.capabilities.command_modes, rate_hz=self.device_rate_hz
                    )
                    self._t0 = now_s
                    self._latest_at_s = None
                    return
            time.sleep(0.002)
        raise DeviceFault(f"{self.name}: no HELLO_ACK within {self.activate_timeout_s} s", adapter=self.name)

    def _on_deactivate(self) -> None:
        self._frame(FrameType.BYE, b"")

    def _on_cleanup(self) -> None:
        self._close()

    # cyclic ------------------------------------------------------------------------------
    def read(self, now_s: float, dt_s: float) -> Sample:
        for fr in self._guard(self._receive, "receive"):
            if fr.type is not FrameType.SAMPLE:
                continue
            self.stats.frames_rx += 1
            if not self._rx.accept(fr.seq):
                continue
            self._latest = framing.parse_sample(fr.payload)
            self._latest_at_s = now_s
            self.device_flags = fr.flags
        self.stats.seq_gaps = self._rx.gaps
        since = self._latest_at_s if self._latest_at_s is not None else self._t0
        if now_s - since > self.stale_after_s:
            raise DeviceFault(
                f"{self.name}: no sample for {now_s - since:.3f} s (stale after {self.stale_after_s} s)",
                adapter=self.name,
            )
        if self._latest is None:
            return {}
        return self._latest

    def write(self, now_s: float, dt_s: float, command: DeviceCommand) -> None:
        self._frame(
            FrameType.COMMAND, framing.command_payload(command), flags=framing.command_flags(command), now_s=now_s
        )

    def _frame(self, type_: FrameType, payload: bytes, *, flags: int = 0, now_s: float = 0.0) -> None:
        data = framing.encode(type_, self._seq_tx, int(now_s * 1e6), payload, flags)
        self._seq_tx = (self._seq_tx + 1) & 0xFFFFFFFF
        self._guard(lambda: self._send(data), "send")
        self.stats.frames_tx += 1

    def _guard(self, fn, what: str):
        try:
            return fn()
        except DeviceFault:
            raise
        except Exception as exc:  # vendor errors: OSError, serial.SerialException...
            raise DeviceFault(f"{self.name}: {what} failed: {exc}", adapter=self.name) from exc
