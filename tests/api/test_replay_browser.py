"""End to end as an engineer uses it: `mrlab serve`, a simulated run, and the run's
viewer page opened in headless Chromium with `?token=`: the page logs in (cookie), loads
the web viewer from the service itself and paints the run (skipped without chromium)."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time

import httpx
import pytest

from tests.replay.replay_browser import busy_fraction, chromium, screenshot

pytestmark = pytest.mark.skipif(chromium() is None, reason="chromium is not installed (apt-get install -y chromium)")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def server(tmp_path):
    """(base URL, env) of `mrlab serve` on a fresh data folder."""
    port = _free_port()
    env = dict(os.environ, MRLAB_DATA_DIR=str(tmp_path / "data"), MRLAB_PORT=str(port),
               MRLAB_CACHE_DIR=str(tmp_path / "cache"), RERUN_ANALYTICS="0")
    log = open(tmp_path / "serve.log", "wb")
    proc = subprocess.Popen([sys.executable, "-m", "mrlab.cli.main", "serve"], env=env, stdout=log, stderr=subprocess.STDOUT)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                if httpx.get(f"{base}/health", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            assert proc.poll() is None and time.monotonic() < deadline, (tmp_path / "serve.log").read_text()[-3000:]
            time.sleep(0.2)
        yield base, env
    finally:
        proc.terminate()
        proc.wait(timeout=30)
        log.close()


def _token(env: dict, scope: str) -> str:
    out = subprocess.run([sys.executable, "-m", "mrlab.cli.main", "token", "create", "--name", f"t-{scope}",
                          "--scope", scope], env=env, capture_output=True, text=True, check=True).stdout
    return next(w for w in out.split() if w.startswith("mrlab_"))


def test_viewer_page_paints_the_run_from_the_service(server):
    base, env = server
    rig, reader = _token(env, "read,upload"), _token(env, "read")
    r = httpx.post(f"{base}/api/v1/simulations", headers={"Authorization": f"Bearer {rig}"},
                   json={"protocol": "staircase", "seed": 1}, timeout=120)
    assert r.status_code == 201, r.text
    run_id = r.json()["run"]["id"]
    png, requests, started = screenshot(f"{base}/api/v1/runs/{run_id}/viewer?token={reader}",
                                        wait_js="document.body && document.body.dataset.viewer === 'started'",
                                        settle_s=2.0, timeout_s=120.0,
                                        until=lambda p: busy_fraction(p)[0] > 0.05 and busy_fraction(p)[1] > 200)
    if os.environ.get("MRLAB_SCREENSHOT_DIR"):  # keep the picture for a person to look at
        from pathlib import Path

        Path(os.environ["MRLAB_SCREENSHOT_DIR"], "viewer-from-service.png").write_bytes(png)
    busy, colours = busy_fraction(png)
    assert started, "the viewer did not start"
    assert busy > 0.05 and colours > 200, (busy, colours)
    served = {r["url"].split("?")[0].rsplit("/", 1)[-1]: r.get("status") for r in requests if r["url"].startswith(base)}
    assert served.get("recording.rrd") == 200, served  # the recording itself, by the page's ticket
    assert served.get("re_viewer_bg.wasm") == 200 and served.get("re_viewer.js") == 200, served
    assert "token=" not in "".join(r["url"] for r in requests if "recording.rrd" in r["url"])
    outside = [r for r in requests if not r["url"].startswith((base, "data:", "blob:", "about:"))]
    assert outside == []
