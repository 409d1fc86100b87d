"""Live-session safety figures: how long a revoked token keeps an open WebSocket (5 trials;
the README promises within a second), and an e-stop at a 1 Hz loop (3 trials): the reply
(it must not wait for the loop's next period, 1 s here) and the finished file, in seconds.
Prints table rows (harness.emit).

    .venv/bin/python benchmarks/bench_live_safety.py
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from pathlib import Path

import harness as h
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from mrlab.api.app import create_app
from mrlab.services import Services
from mrlab.session import manager as M
from mrlab.session.manager import SessionManager
from mrlab.session.messages import SessionRequest
from mrlab.settings import Settings
from mrlab.store.catalog.tokens import create_token

REVOKE_TRIALS, ESTOP_TRIALS = 5, 3
ESTOP_RATE_HZ = 1.0


def revoke_waits(d: Path) -> list[float]:
    """Seconds from a token's revocation to its open WebSocket closing, per trial."""
    svc = Services(Settings(data_dir=d / "data", auto_validate=False))
    admin, _ = create_token(svc.catalog, "admin", ["admin"])
    auth = {"Authorization": f"Bearer {admin}"}
    waits = []
    try:
        with TestClient(create_app(svc.settings, svc)) as c:
            sid = c.post("/api/v1/sessions", headers=auth, json={"adapter": "sim", "duration_s": 120, "rate_hz": 500,
                                                                 "heartbeat_timeout_s": 0}).json()["id"]
            for i in range(REVOKE_TRIALS):
                b, row = create_token(svc.catalog, f"op{i}", ["drive"])
                with c.websocket_connect(f"/api/v1/sessions/{sid}/stream?token={b}") as ws:
                    ws.send_json({"type": "heartbeat"})
                    while ws.receive_json()["type"] != "ack":
                        pass
                    c.delete(f"/api/v1/tokens/{row.id}", headers=auth)
                    t0 = time.monotonic()
                    try:
                        while True:
                            ws.receive_json()
                    except WebSocketDisconnect:
                        waits.append(time.monotonic() - t0)
            c.post(f"/api/v1/sessions/{sid}/stop", headers=auth)
    finally:
        svc.shutdown()
    return waits


def estop_times(d: Path) -> tuple[list[float], list[float]]:
    """(reply s, file finished s) of an e-stop mid-period at a 1 Hz loop, per trial."""
    M.check_rate = lambda a, r: None  # 1 Hz is below the service's allowed rates: this bench's own manager
    m = SessionManager(d / "runs2", heartbeat_timeout_s=None)
    rep, fin = [], []
    try:
        for _ in range(ESTOP_TRIALS):
            info = m.start(SessionRequest(adapter="sim", duration_s=60, rate_hz=ESTOP_RATE_HZ))
            time.sleep(1.3)
            t0 = time.monotonic()
            m.estop(info.id, wait_s=None)
            rep.append(time.monotonic() - t0)
            m.wait(info.id, 10)
            fin.append(time.monotonic() - t0)
    finally:
        m.shutdown()
    return rep, fin


def main() -> int:
    print(f"bench_live_safety: {h.load()}")
    d = Path(tempfile.mkdtemp(prefix="mrlab-bench-safety-"))
    try:
        waits = revoke_waits(d)
        rep, fin = estop_times(d)
    finally:
        shutil.rmtree(d, ignore_errors=True)
    h.emit(f"revoked token -> its open WebSocket closed ({REVOKE_TRIALS} trials)", "< 1 s",
           f"max {max(waits):.3f} s ({', '.join(f'{w:.3f}' for w in waits)})", h.verdict(max(waits), "<", 1.0),
           level="kernel", note="the app in-process (TestClient)")
    period = 1.0 / ESTOP_RATE_HZ
    h.emit(f"e-stop reply at a {ESTOP_RATE_HZ:g} Hz loop ({ESTOP_TRIALS} trials)", f"< {period:g} s (one period)",
           f"max {max(rep) * 1e3:.1f} ms ({', '.join(f'{x * 1e3:.1f}' for x in rep)} ms)", h.verdict(max(rep), "<", period),
           level="kernel", note="SessionManager in-process")
    h.emit(f"e-stop -> run file finished at a {ESTOP_RATE_HZ:g} Hz loop ({ESTOP_TRIALS} trials)", "(reported)",
           f"max {max(fin) * 1e3:.0f} ms ({', '.join(f'{x * 1e3:.0f}' for x in fin)} ms)", "-",
           level="kernel", note="SessionManager in-process")
    return 0


if __name__ == "__main__":
    sys.exit(main())
