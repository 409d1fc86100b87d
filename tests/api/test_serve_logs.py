"""A real `mrlab serve`, its output captured: requests carrying `?token=` (a browser's
first page load, a WebSocket, a mistaken API call) and a bearer header leave access-log
lines, none of which holds the token."""

from __future__ import annotations

import asyncio
import os
import socket
import subprocess
import sys
import time

import httpx


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def _websocket(url: str) -> None:
    import websockets

    try:
        async with websockets.connect(url, open_timeout=10) as ws:
            await asyncio.wait_for(ws.recv(), 10)
    except Exception:
        pass


def test_no_token_reaches_the_log_of_a_real_server(tmp_path):
    port = _free_port()
    data = tmp_path / "data"
    env = dict(os.environ, MRLAB_DATA_DIR=str(data), MRLAB_PORT=str(port), RERUN_ANALYTICS="0")
    log_path = tmp_path / "serve.log"
    with open(log_path, "wb") as log:
        proc = subprocess.Popen([sys.executable, "-m", "mrlab.cli.main", "serve"], env=env, stdout=log,
                                stderr=subprocess.STDOUT)
        base = f"http://127.0.0.1:{port}"
        try:
            deadline = time.monotonic() + 60
            while True:
                try:
                    if httpx.get(f"{base}/health", timeout=2).status_code == 200:
                        break
                except httpx.HTTPError:
                    pass
                assert proc.poll() is None and time.monotonic() < deadline, log_path.read_text()[-3000:]
                time.sleep(0.2)
            admin = (data / "admin-token").read_text().strip()
            secret = admin.split("_", 2)[2]
            for path in ("/api/v1/runs/nope/viewer", "/api/v1/runs", "/health", "/api/v1/reports/2026-01-01"):
                httpx.get(f"{base}{path}?token={admin}", timeout=10, follow_redirects=False)
            httpx.get(f"{base}/api/v1/runs?limit=1&token={admin}&x=1", timeout=10)
            httpx.get(f"{base}/api/v1/runs", headers={"Authorization": f"Bearer {admin}"}, timeout=10)
            asyncio.run(_websocket(f"ws://127.0.0.1:{port}/api/v1/sessions/nope/stream?token={admin}&rate_hz=20"))
            time.sleep(0.5)
        finally:
            proc.terminate()
            proc.wait(timeout=30)
    text = log_path.read_text()
    if os.environ.get("MRLAB_SHOW_LOG"):
        print(text)
    assert secret not in text, [line for line in text.splitlines() if secret in line]
    redacted = [line for line in text.splitlines() if "token=[redacted]" in line]
    assert len(redacted) >= 6, text[-3000:]  # the five GETs and the WebSocket were all logged, redacted
    assert any("WebSocket" in line for line in redacted), text[-3000:]
