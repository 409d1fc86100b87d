"""Headless Chromium for viewer tests: a static file server and a screenshot taken
through the DevTools protocol once the page says the viewer started."""

from __future__ import annotations

import asyncio
import base64
import functools
import json
import shutil
import subprocess
import tempfile
import threading
import time
import urllib.request
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

CHROMIUM_FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]


def chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


class _Quiet(SimpleHTTPRequestHandler):
    def log_message(self, *args) -> None:
        pass


class StaticServer:
    """Serve `root` on 127.0.0.1 (random port) in a thread, as a context manager."""

    def __init__(self, root: Path) -> None:
        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(_Quiet, directory=str(root)))
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}"

    def __enter__(self) -> StaticServer:
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()
        return self

    def __exit__(self, *exc) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


def screenshot(url: str, *, wait_js: str | None, settle_s: float, width: int = 1400, height: int = 900,
               timeout_s: float = 60.0, until=None) -> tuple[bytes, list[dict], bool]:
    """(PNG bytes, network requests [{url, type, status}], whether `wait_js` became true). With
    `until(png) -> bool`, screenshots repeat after `settle_s` until it holds or time runs out."""
    import websockets

    exe = chromium()
    assert exe, "chromium is not installed"
    # chromium's helper processes may still write to the profile as it exits
    with tempfile.TemporaryDirectory(prefix="mrlab-chromium-", ignore_cleanup_errors=True) as profile:
        proc = subprocess.Popen(
            [exe, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", f"--window-size={width},{height}",
             "--remote-debugging-port=0", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
        )
        try:
            port_file = Path(profile) / "DevToolsActivePort"
            deadline = time.monotonic() + 30
            while not (port_file.exists() and len(port_file.read_text().split()) >= 2):
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise RuntimeError("chromium did not open its DevTools port")
                time.sleep(0.05)
            port = port_file.read_text().split()[0]
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json", timeout=10) as resp:
                page = next(t for t in json.load(resp) if t["type"] == "page")["webSocketDebuggerUrl"]
            return asyncio.run(_drive(websockets, page, url, wait_js, settle_s, width, height, timeout_s, until))
        finally:
            _stop_group(proc)


def _stop_group(proc: subprocess.Popen) -> None:
    """Stop chromium and its helper processes (its own session), so none outlives the test."""
    import os
    import signal

    for sig, wait_s in ((signal.SIGTERM, 10), (signal.SIGKILL, 10)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(timeout=wait_s)
            break
        except subprocess.TimeoutExpired:
            continue
    time.sleep(0.2)  # helpers of the group exit after the browser


async def _drive(websockets, page: str, url: str, wait_js, settle_s, width, height, timeout_s, until):
    requests: list[dict] = []
    async with websockets.connect(page, max_size=1 << 28) as ws:
        counter = 0

        async def call(method: str, **params):
            nonlocal counter
            counter += 1
            my = counter
            await ws.send(json.dumps({"id": my, "method": method, "params": params}))
            while True:
                msg = json.loads(await ws.recv())
                if msg.get("method") == "Network.requestWillBeSent":
                    p = msg["params"]
                    requests.append({"url": p["request"]["url"], "type": p.get("type", ""), "id": p.get("requestId")})
                elif msg.get("method") == "Network.responseReceived":
                    p = msg["params"]
                    for r in requests:
                        if r.get("id") == p.get("requestId"):
                            r["status"] = p["response"]["status"]
                if msg.get("id") == my:
                    return msg.get("result", {})

        await call("Network.enable")
        await call("Page.enable")
        await call("Emulation.setDeviceMetricsOverride", width=width, height=height, deviceScaleFactor=1, mobile=False)
        await call("Page.navigate", url=url)
        ready = wait_js is None
        deadline = time.monotonic() + timeout_s
        while not ready and time.monotonic() < deadline:
            r = await call("Runtime.evaluate", expression=wait_js, returnByValue=True)
            ready = r.get("result", {}).get("value") is True
            if not ready:
                await asyncio.sleep(0.25)
        await asyncio.sleep(settle_s)
        while True:
            png = base64.b64decode((await call("Page.captureScreenshot", format="png"))["data"])
            if until is None or until(png) or time.monotonic() > deadline:
                return png, requests, ready
            await asyncio.sleep(1.0)


def busy_fraction(png: bytes) -> tuple[float, int]:
    """(fraction of pixels unlike the most common colour, number of distinct colours)."""
    import io

    import numpy as np
    from PIL import Image

    px = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).reshape(-1, 3)
    packed = (px[:, 0].astype(np.int64) << 16) | (px[:, 1].astype(np.int64) << 8) | px[:, 2]
    values, counts = np.unique(packed, return_counts=True)
    return 1.0 - counts.max() / packed.size, int(values.size)
