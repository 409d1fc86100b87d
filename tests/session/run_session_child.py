"""Child process for the kill -9 tests: runs a long simulator session in DATA_DIR (a
protocol if a second argument names one) and prints 'started <id>' once the loop runs;
the parent kills it mid-way."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from mrlab.session.manager import SessionManager
from mrlab.session.messages import Command, SessionRequest

manager = SessionManager(Path(sys.argv[1]), flush_s=0.5, heartbeat_timeout_s=None)  # no operator: no watchdog
protocol = sys.argv[2] if len(sys.argv) > 2 else None
if protocol:
    info = manager.start(SessionRequest(adapter="sim", protocol=protocol, rate_hz=500, metadata={"operator": "kill-test"}))
else:
    info = manager.start(SessionRequest(adapter="sim", duration_s=60.0, metadata={"operator": "kill-test"}))
    manager.command(info.id, Command(q1_m=0.003, speed_m_s=0.01))
time.sleep(0.2)
print("started", info.id, flush=True)
while True:
    time.sleep(1)
