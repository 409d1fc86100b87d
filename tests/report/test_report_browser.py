"""The HTML report rendered by headless Chromium from a file:// URL (offline): the page
paints its summary (red regression banner and cards), not a blank page."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from mrlab.report import NightlyOptions, run_nightly

CHROMIUM = Path("/usr/bin/chromium")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@pytest.mark.skipif(not CHROMIUM.exists(), reason="/usr/bin/chromium is not installed (apt-get install -y chromium)")
def test_chromium_shows_the_summary(services, seeded, tmp_path):
    Image = pytest.importorskip("PIL.Image", reason="Pillow decodes the screenshot")
    html = run_nightly(services, NightlyOptions(date="2026-12-07", workers=1)).paths["html"]
    png = tmp_path / "shot.png"
    proc = subprocess.run([str(CHROMIUM), *FLAGS, f"--user-data-dir={tmp_path / 'profile'}", f"--screenshot={png}",
                           "--window-size=1200,900", html.resolve().as_uri()],
                          capture_output=True, text=True, timeout=120)
    assert png.exists(), f"no screenshot; chromium said: {proc.stderr[-2000:]}"
    px = np.asarray(Image.open(png).convert("RGB")).astype(int)
    assert px.shape == (900, 1200, 3)
    ink = (px.sum(axis=2) < 600).mean()  # text, borders, plot points
    assert ink > 0.005, f"the page looks blank ({100 * ink:.2f} % non-white pixels)"
    top = px[:300]
    banner = (np.abs(top - [0xFF, 0xEB, 0xEE]).sum(axis=2) < 12).mean()  # the REGRESSION banner's pink
    red = (np.abs(top - [0xC6, 0x28, 0x28]).sum(axis=2) < 60).sum()  # its text and the regressions card
    assert banner > 0.02 and red > 200, f"no regression summary painted (banner {banner:.3f}, red px {red})"
