"""A fake rig target, run as its own process, speaking mrlab's framing (FRAMING.md) over a
real pty (serial) or loopback UDP. Its plant is deliberately simple and known: each motor
master axis follows its position setpoint as a first-order lag (tau = 20 ms), the slave
follows the motor with tau = 50 ms, and line i's pressure is K * (motor_i - slave_i).
In the pressure loop an axis moves its motor to drive its line to the setpoint.

    python fake_device.py serial [--corrupt-every N]   -> prints the pty slave path
    python fake_device.py udp                          -> prints the bound UDP port
"""

from __future__ import annotations

import argparse
import math
import os
import select
import socket
import sys
import time
import tty

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "src"))

from mrlab.devices import framing  # noqa: E402
from mrlab.devices.framing import FrameType  # noqa: E402

TAU_MOTOR_S = 0.02
TAU_SLAVE_S = 0.05
K_PA_PER_M = 2.0e6


class Plant:
    def __init__(self) -> None:
        self.motor = [0.0, 0.0, 0.0]
        self.slave = [0.0, 0.0, 0.0]
        self.cmd = framing.DeviceCommand()
        self.estopped = False

    def step(self, dt: float) -> dict[str, float]:
        c = self.cmd
        targets = [c.q1_m, c.q2_m, c.z_m]
        psets = [c.line1_pa, c.line2_pa, c.line3_pa]
        for i in range(3):
            if self.estopped:
                continue
            if c.pressure_loop >> i & 1:
                targets[i] = self.slave[i] + psets[i] / K_PA_PER_M
            self.motor[i] += (targets[i] - self.motor[i]) * (1 - math.exp(-dt / TAU_MOTOR_S))
            self.slave[i] += (self.motor[i] - self.slave[i]) * (1 - math.exp(-dt / TAU_SLAVE_S))
        s = {f"slave_{a}": v for a, v in zip(("q1", "q2", "z"), self.slave)}
        s.update({f"motor_{a}": v for a, v in zip(("q1", "q2", "z"), self.motor)})
        for i in range(3):
            s[f"line{i + 1}"] = K_PA_PER_M * (self.motor[i] - self.slave[i])
        s["imu_qw"] = 1.0
        return s


def serve(send, receive, rate_hz: float, corrupt_every: int) -> None:
    plant = Plant()
    seq = 0
    streaming = False
    period = 1.0 / rate_hz
    t0 = time.monotonic()
    next_t = t0
    while True:
        for fr in receive(max(0.0, next_t - time.monotonic())):
            if fr.type is FrameType.HELLO:
                streaming = True
                send(framing.encode(FrameType.HELLO_ACK, seq, 0, framing.rate_payload(rate_hz)))
                seq += 1
            elif fr.type is FrameType.COMMAND:
                plant.cmd = framing.parse_command(fr)
                plant.estopped = plant.estopped or plant.cmd.estop
            elif fr.type is FrameType.BYE:
                streaming = False
        now = time.monotonic()
        if now < next_t:
            continue
        next_t += period
        sample = plant.step(period)
        if streaming:
            data = framing.encode(FrameType.SAMPLE, seq, int((now - t0) * 1e6), framing.sample_payload(sample),
                                  flags=0x10 if plant.estopped else 0)  # fmt: skip
            if corrupt_every and seq % corrupt_every == 0:
                data = b"\x00\xaa" + data[:30] + bytes([data[30] ^ 0xFF]) + data[31:]
            send(data)
            seq += 1


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("link", choices=("serial", "udp"))
    ap.add_argument("--rate-hz", type=float, default=500.0)
    ap.add_argument("--corrupt-every", type=int, default=0)
    args = ap.parse_args()
    if args.link == "serial":
        master, slave = os.openpty()
        tty.setraw(slave)
        print(os.ttyname(slave), flush=True)
        decoder = framing.StreamDecoder()

        def send(data: bytes) -> None:
            os.write(master, data)

        def receive(timeout: float):
            r, _, _ = select.select([master], [], [], timeout)
            return decoder.feed(os.read(master, 65536)) if r else []

    else:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        print(sock.getsockname()[1], flush=True)
        peer: list = [None]

        def send(data: bytes) -> None:
            if peer[0] is not None:
                sock.sendto(data, peer[0])

        def receive(timeout: float):
            r, _, _ = select.select([sock], [], [], timeout)
            if not r:
                return []
            data, addr = sock.recvfrom(2048)
            peer[0] = addr
            try:
                return [framing.decode(data)]
            except framing.FrameError:
                return []

    serve(send, receive, args.rate_hz, args.corrupt_every)


if __name__ == "__main__":
    main()
