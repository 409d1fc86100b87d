"""Binary frames between mrlab and a rig's real-time target, the same bytes over serial
(a byte stream: `StreamDecoder` finds frames and resynchronises) and UDP (one frame per
datagram). Full layout and the exchange in `FRAMING.md` beside this file.

    offset size  field
    0      2     magic  0xAA 0x55
    2      1     version (1)
    3      1     type   (FrameType)
    4      2     flags  (u16; SAMPLE: device fault bits; COMMAND: pressure-loop bits 0-2, bit 15 e-stop)
    6      2     length of the payload in bytes (u16)
    8      4     sequence number (u32, +1 per frame per direction, wraps)
    12     8     stamp_us: sender's clock, microseconds (u64)
    20     n     payload: little-endian float64 values, layout fixed by type
    20+n   4     CRC-32 (IEEE, zlib.crc32) of bytes 2 .. 20+n (everything but magic and CRC)

All integers little-endian. Values in SI units (m, Pa, N, rad).
"""

from __future__ import annotations

import enum
import struct
import zlib
from dataclasses import dataclass

from mrlab.devices.port import MEASURED_SIGNALS, DeviceCommand

MAGIC = b"\xaa\x55"
VERSION = 1
HEADER = struct.Struct("<2sBBHHIQ")  # magic, version, type, flags, length, seq, stamp_us
CRC = struct.Struct("<I")
HEADER_SIZE = HEADER.size  # 20
MAX_PAYLOAD = 1024


class FrameType(enum.IntEnum):
    SAMPLE = 1  # device -> host: SAMPLE_FIELDS
    COMMAND = 2  # host -> device: COMMAND_FIELDS
    HELLO = 3  # host -> device: empty payload; the device answers HELLO_ACK
    HELLO_ACK = 4  # device -> host: payload = one float64, the device's sample rate in Hz
    BYE = 5  # host -> device: stop streaming


SAMPLE_FIELDS: tuple[str, ...] = MEASURED_SIGNALS  # 21 float64 = 168 bytes
COMMAND_FIELDS: tuple[str, ...] = ("q1_m", "q2_m", "z_m", "line1_pa", "line2_pa", "line3_pa")  # 48 bytes
_SAMPLE = struct.Struct("<" + "d" * len(SAMPLE_FIELDS))
_COMMAND = struct.Struct("<" + "d" * len(COMMAND_FIELDS))
_RATE = struct.Struct("<d")
PAYLOAD_SIZE = {
    FrameType.SAMPLE: _SAMPLE.size,
    FrameType.COMMAND: _COMMAND.size,
    FrameType.HELLO: 0,
    FrameType.HELLO_ACK: _RATE.size,
    FrameType.BYE: 0,
}
ESTOP_FLAG = 0x8000


class FrameError(ValueError):
    """A byte string that is not a valid frame (names what is wrong)."""


@dataclass(frozen=True)
class Frame:
    type: FrameType
    seq: int
    stamp_us: int
    flags: int
    payload: bytes


def encode(type_: FrameType, seq: int, stamp_us: int, payload: bytes = b"", flags: int = 0) -> bytes:
    """One frame's bytes."""
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes exceeds MAX_PAYLOAD={MAX_PAYLOAD}")
    head = HEADER.pack(MAGIC, VERSION, int(type_), flags & 0xFFFF, len(payload), seq & 0xFFFFFFFF, stamp_us & (2**64 - 1))
    body = head + payload
    return body + CRC.pack(zlib.crc32(memoryview(body)[2:]))


def decode(data: bytes) -> Frame:
    """Parse exactly one frame (a UDP datagram); FrameError if it is not one."""
    if len(data) < HEADER_SIZE + CRC.size:
        raise FrameError(f"frame of {len(data)} bytes is shorter than the {HEADER_SIZE + CRC.size}-byte minimum")
    magic, version, type_, flags, length, seq, stamp = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise FrameError(f"bad magic {magic.hex()}")
    if version != VERSION:
        raise FrameError(f"unsupported version {version}")
    if len(data) != HEADER_SIZE + length + CRC.size:
        raise FrameError(f"length field {length} does not match frame of {len(data)} bytes")
    (crc,) = CRC.unpack_from(data, HEADER_SIZE + length)
    if zlib.crc32(memoryview(data)[2 : HEADER_SIZE + length]) != crc:
        raise FrameError("CRC mismatch")
    return _checked(type_, seq, stamp, flags, bytes(data[HEADER_SIZE : HEADER_SIZE + length]))


def _checked(type_: int, seq: int, stamp: int, flags: int, payload: bytes) -> Frame:
    try:
        ft = FrameType(type_)
    except ValueError:
        raise FrameError(f"unknown frame type {type_}") from None
    if len(payload) != PAYLOAD_SIZE[ft]:
        raise FrameError(f"{ft.name} payload is {len(payload)} bytes, expected {PAYLOAD_SIZE[ft]}")
    return Frame(ft, seq, stamp, flags, payload)


class StreamDecoder:
    """Frames out of a byte stream that may start mid-frame or carry line noise: on a bad
    magic, length or CRC it drops one byte and searches for the next magic."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self.crc_errors = 0
        self.resync_bytes = 0

    def feed(self, data: bytes) -> list[Frame]:
        self._buf += data
        out: list[Frame] = []
        buf = self._buf
        while True:
            i = buf.find(MAGIC)
            if i < 0:
                keep = 1 if buf[-1:] == MAGIC[:1] else 0
                self.resync_bytes += len(buf) - keep
                del buf[: len(buf) - keep]
                break
            if i:
                self.resync_bytes += i
                del buf[:i]
            if len(buf) < HEADER_SIZE:
                break
            _, version, type_, flags, length, seq, stamp = HEADER.unpack_from(buf)
            if version != VERSION or length > MAX_PAYLOAD:
                self.resync_bytes += 1
                del buf[:1]
                continue
            end = HEADER_SIZE + length + CRC.size
            if len(buf) < end:
                break
            (crc,) = CRC.unpack_from(buf, HEADER_SIZE + length)
            if zlib.crc32(memoryview(buf)[2 : HEADER_SIZE + length]) != crc:
                self.crc_errors += 1
                del buf[:1]
                continue
            try:
                out.append(_checked(type_, seq, stamp, flags, bytes(buf[HEADER_SIZE : HEADER_SIZE + length])))
            except FrameError:
                self.crc_errors += 1
            del buf[:end]
        return out


# payload helpers ---------------------------------------------------------------------------
def sample_payload(sample: dict[str, float]) -> bytes:
    return _SAMPLE.pack(*(float(sample.get(k, 0.0)) for k in SAMPLE_FIELDS))


def parse_sample(payload: bytes) -> dict[str, float]:
    return dict(zip(SAMPLE_FIELDS, _SAMPLE.unpack(payload)))


def command_payload(cmd: DeviceCommand) -> bytes:
    return _COMMAND.pack(cmd.q1_m, cmd.q2_m, cmd.z_m, cmd.line1_pa, cmd.line2_pa, cmd.line3_pa)


def command_flags(cmd: DeviceCommand) -> int:
    return (cmd.pressure_loop & 0x7) | (ESTOP_FLAG if cmd.estop else 0)


def parse_command(frame: Frame) -> DeviceCommand:
    q1, q2, z, p1, p2, p3 = _COMMAND.unpack(frame.payload)
    return DeviceCommand(q1, q2, z, p1, p2, p3, pressure_loop=frame.flags & 0x7, estop=bool(frame.flags & ESTOP_FLAG))


def rate_payload(rate_hz: float) -> bytes:
    return _RATE.pack(rate_hz)


def parse_rate(payload: bytes) -> float:
    return _RATE.unpack(payload)[0]


class SeqTracker:
    """Counts frames lost or reordered from the u32 sequence numbers."""

    def __init__(self) -> None:
        self.last: int | None = None
        self.gaps = 0
        self.stale = 0

    def accept(self, seq: int) -> bool:
        """True if `seq` is newer than the last one (older frames are stale: drop them)."""
        if self.last is not None:
            delta = (seq - self.last) & 0xFFFFFFFF
            if delta == 0 or delta > 0x7FFFFFFF:
                self.stale += 1
                return False
            self.gaps += delta - 1
        self.last = seq
        return True
