"""Live-session safety figures: how long a revoked token keeps an open WebSocket (5 trials),
and an e-stop at a 1 Hz loop (3 trials): the reply and the finished file, in seconds.
Run: .venv/bin/python benchmarks/bench_live_safety.py"""
import tempfile
import time
from pathlib import Path

from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from mrlab.api.app import create_app
from mrlab.services import Services
from mrlab.session import manager as M
from mrlab.session.manager import SessionManager
from mrlab.session.messages import SessionRequest
from mrlab.settings import Settings
from mrlab.store.catalog.tokens import create_token

d = Path(tempfile.mkdtemp())
svc = Services(Settings(data_dir=d / "data", auto_validate=False))
admin, _ = create_token(svc.catalog, "admin", ["admin"])
A = {"Authorization": f"Bearer {admin}"}
waits = []
with TestClient(create_app(svc.settings, svc)) as c:
    sid = c.post("/api/v1/sessions", headers=A, json={"adapter": "sim", "duration_s": 120, "rate_hz": 500, "heartbeat_timeout_s": 0}).json()["id"]
    for i in range(5):
        b, row = create_token(svc.catalog, f"op{i}", ["drive"])
        with c.websocket_connect(f"/api/v1/sessions/{sid}/stream?token={b}") as ws:
            ws.send_json({"type": "heartbeat"})
            while ws.receive_json()["type"] != "ack":
                pass
            c.delete(f"/api/v1/tokens/{row.id}", headers=A)
            t0 = time.monotonic()
            try:
                while True:
                    ws.receive_json()
            except WebSocketDisconnect:
                waits.append(time.monotonic() - t0)
    c.post(f"/api/v1/sessions/{sid}/stop", headers=A)
print("revoke->close s:", [round(w, 3) for w in waits], "max", round(max(waits), 3))
svc.shutdown()
M.check_rate = lambda a, r: None
m = SessionManager(d / "runs2", heartbeat_timeout_s=None)
rep, fin = [], []
for _ in range(3):
    info = m.start(SessionRequest(adapter="sim", duration_s=60, rate_hz=1.0))
    time.sleep(1.3)
    t0 = time.monotonic()
    m.estop(info.id, wait_s=None)
    rep.append(time.monotonic() - t0)
    m.wait(info.id, 10)
    fin.append(time.monotonic() - t0)
print("estop at 1 Hz: reply s", [round(x, 4) for x in rep], "file finished s", [round(x, 3) for x in fin])
m.shutdown()
