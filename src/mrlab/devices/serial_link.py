"""A rig on a serial line (pyserial), speaking the frames of `FRAMING.md`."""

from __future__ import annotations

import serial

from mrlab.devices.framed import FramedAdapter
from mrlab.devices.framing import Frame, StreamDecoder


class SerialAdapter(FramedAdapter):
    """`port` is a device path (`/dev/ttyUSB0`) or any pyserial URL; 8N1, no flow control."""

    name = "serial"

    def __init__(self, port: str, *, baudrate: int = 2_000_000, **kw) -> None:
        super().__init__(**kw)
        if not port:
            raise ValueError("port must name a serial device, got an empty string")
        self.port = port
        self.baudrate = baudrate
        self._ser: serial.Serial | None = None
        self._decoder = StreamDecoder()

    def _open(self) -> None:
        self._ser = serial.serial_for_url(self.port, baudrate=self.baudrate, timeout=0, write_timeout=0.05)
        self._ser.reset_input_buffer()

    def _close(self) -> None:
        if self._ser is not None:
            self._ser.close()
            self._ser = None

    def _send(self, data: bytes) -> None:
        assert self._ser is not None
        self._ser.write(data)

    def _receive(self) -> list[Frame]:
        assert self._ser is not None
        n = self._ser.in_waiting
        if not n:
            return []
        frames = self._decoder.feed(self._ser.read(n))
        self.stats.crc_errors = self._decoder.crc_errors
        self.stats.resync_bytes = self._decoder.resync_bytes
        return frames
