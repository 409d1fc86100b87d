"""Fixtures: a fake device process (tests/devices/fake_device.py) on a pty or loopback UDP."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

FAKE = Path(__file__).with_name("fake_device.py")


def start_fake(link: str, *extra: str) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen([sys.executable, str(FAKE), link, *extra], stdout=subprocess.PIPE, text=True)
    line = proc.stdout.readline().strip()
    if not line:
        proc.kill()
        raise RuntimeError("fake device did not start")
    return proc, line


@pytest.fixture
def fake_device():
    procs: list[subprocess.Popen] = []

    def start(link: str, *extra: str) -> str:
        proc, where = start_fake(link, *extra)
        procs.append(proc)
        return where

    yield start
    for p in procs:
        p.kill()
        p.wait(timeout=5)
