"""The offline web viewer: assets extracted from the rerun binary, a self-contained page,
and that page rendering a recording in headless Chromium (skipped without chromium)."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from mrlab.replay import export_rrd, viewer_assets_dir, viewer_page
from mrlab.replay.viewer import ASSET_FILES, DEFAULT_ASSETS_URL
from tests.replay.replay_browser import StaticServer, busy_fraction, chromium, screenshot
from tests.replay.replay_helpers import staircase_signals, with_events


@pytest.fixture(scope="module")
def assets(tmp_path_factory):
    return viewer_assets_dir(tmp_path_factory.mktemp("cache"))


def test_assets_come_from_the_installed_rerun(assets):
    assert sorted(p.name for p in assets.iterdir() if p.name != "manifest.json") == sorted(ASSET_FILES)
    assert (assets / "re_viewer_bg.wasm").read_bytes()[:4] == b"\0asm"
    assert "wasm_bindgen" in (assets / "re_viewer.js").read_text()
    mtime = (assets / "re_viewer_bg.wasm").stat().st_mtime_ns
    assert viewer_assets_dir(assets.parent) == assets  # cached: not extracted again
    assert (assets / "re_viewer_bg.wasm").stat().st_mtime_ns == mtime


def test_truncated_assets_are_extracted_again(assets, tmp_path):
    import shutil

    copy = tmp_path / assets.name
    shutil.copytree(assets, copy)
    (copy / "re_viewer.js").write_text("truncated")
    again = viewer_assets_dir(tmp_path)
    assert (again / "re_viewer.js").stat().st_size == (assets / "re_viewer.js").stat().st_size


def test_page_is_self_contained():
    page = viewer_page("/api/v1/runs/abc/rrd")
    assert '"/api/v1/runs/abc/rrd"' in page
    assert f'src="{DEFAULT_ASSETS_URL}re_viewer.js"' in page
    assert not re.search(r"https?://", page)  # no CDN, no fonts, nothing fetched from outside
    assert "connect-src 'self' blob: data:" in page  # and the viewer may only call home


def test_page_csp_admits_the_data_origin():
    page = viewer_page("http://lab-server:8000/api/v1/runs/abc/rrd")
    assert "connect-src 'self' http://lab-server:8000 blob: data:" in page


@pytest.mark.parametrize("url", ["", 'x"onload="alert(1)', "a<script>"])
def test_page_refuses_unsafe_urls(url):
    with pytest.raises(ValueError, match="rrd_url"):
        viewer_page(url)


def test_page_refuses_bad_assets_url_and_renderer():
    with pytest.raises(ValueError, match="assets_url"):
        viewer_page("/x.rrd", assets_url="/no-slash")
    with pytest.raises(ValueError, match="renderer"):
        viewer_page("/x.rrd", renderer="vulkan")


def drawn(png: bytes) -> bool:
    """A drawn dashboard (panels, plots, text) covers much of the page in many colours
    (measured: ~13 % off the background, > 1000 colours); a blank page is one colour."""
    busy, colours = busy_fraction(png)
    return busy > 0.05 and colours > 200


needs_chromium = pytest.mark.skipif(chromium() is None, reason="chromium is not installed (apt-get install -y chromium)")


@needs_chromium
def test_viewer_page_renders_the_run_in_headless_chromium(assets, tmp_path):
    site = tmp_path / "site"
    (site / "viewer").mkdir(parents=True)
    (site / "viewer" / "assets").symlink_to(assets, target_is_directory=True)
    export_rrd(with_events(staircase_signals(duration_s=4.0)), site / "run.rrd", kind="staircase", recording_id="r")
    (site / "page.html").write_text(viewer_page("/run.rrd"))
    (site / "empty.html").write_text("<html><body style='margin:0;background:#0d1011'><canvas></canvas></body></html>")
    with StaticServer(site) as srv:
        png, requests, started = screenshot(f"{srv.url}/page.html", wait_js="document.body.dataset.viewer === 'started'",
                                            settle_s=2.0, until=drawn, timeout_s=90.0)
        blank_png, _, _ = screenshot(f"{srv.url}/empty.html", wait_js=None, settle_s=0.5)
    if os.environ.get("MRLAB_SCREENSHOT_DIR"):  # keep the picture for a person to look at
        Path(os.environ["MRLAB_SCREENSHOT_DIR"], "replay-viewer.png").write_bytes(png)
    assert started, "the viewer did not start"
    assert drawn(png), busy_fraction(png)
    assert not drawn(blank_png), busy_fraction(blank_png)  # the same measure calls an empty page blank
    local = [r for r in requests if r["url"].startswith(srv.url)]
    assert {r["url"].rsplit("/", 1)[-1] for r in local} >= {"page.html", "re_viewer.js", "re_viewer_bg.wasm", "run.rrd"}
    # nothing leaves the machine: the page's CSP stops the viewer's analytics and its
    # GitHub release check, which it has no web switch for
    outside = [r for r in requests if not r["url"].startswith((srv.url, "data:", "blob:", "about:"))]
    assert outside == []
