"""A real-time target over UDP: one frame (`FRAMING.md`) per datagram."""

from __future__ import annotations

import socket

from mrlab.devices import framing
from mrlab.devices.framed import FramedAdapter
from mrlab.devices.framing import Frame


class UdpAdapter(FramedAdapter):
    """Sends to `host:port`; receives on `bind_port` (0: any free port, which the target
    learns from the HELLO's source address)."""

    name = "udp"

    def __init__(self, host: str, port: int, *, bind_host: str = "0.0.0.0", bind_port: int = 0, **kw) -> None:
        super().__init__(**kw)
        if not 0 < int(port) < 65536:
            raise ValueError(f"port must be 1..65535, got {port}")
        self.remote = (host, int(port))
        self.bind = (bind_host, int(bind_port))
        self._sock: socket.socket | None = None
        self.bad_datagrams = 0

    def _open(self) -> None:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        s.bind(self.bind)
        s.setblocking(False)
        self._sock = s

    def _close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def _send(self, data: bytes) -> None:
        assert self._sock is not None
        self._sock.sendto(data, self.remote)

    def _receive(self) -> list[Frame]:
        assert self._sock is not None
        out: list[Frame] = []
        while True:
            try:
                data, addr = self._sock.recvfrom(2048)
            except BlockingIOError:
                return out
            except ConnectionRefusedError:  # ICMP port unreachable from an earlier send
                continue
            if addr[0] != self.remote[0] and self.remote[0] not in ("0.0.0.0", "localhost"):
                self.bad_datagrams += 1
                continue
            try:
                out.append(framing.decode(data))
            except framing.FrameError:
                self.bad_datagrams += 1
                self.stats.crc_errors += 1
