"""Rerun's web viewer, served by mrlab itself with no CDN or internet.

The viewer (wasm-bindgen JS + wasm) ships inside the `rerun` binary of rerun-sdk, which
serves it for `rerun --serve-web`. `viewer_assets_dir()` extracts those files once per
rerun version: it starts that binary on loopback with random ports, downloads the
files and stops it, then keeps them in a cache folder. So the assets always match the
installed SDK, and a fresh machine needs nothing beyond `pip install rerun-sdk`.
`viewer_page(rrd_url)` is a self-contained HTML page (no external fonts or scripts)
that loads them and opens the recording.
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path
from urllib.parse import urlsplit

import rerun as rr

from mrlab.errors import ViewerUnavailable

ASSET_FILES = ("re_viewer.js", "re_viewer_bg.wasm", "favicon.ico")
DEFAULT_ASSETS_URL = "/viewer/assets/"
_HOSTING = re.compile(r"web-viewer at http://[^\s:/]+:(\d+)")
_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def rerun_binary() -> Path:
    """The `rerun` executable bundled with rerun-sdk (rerun_cli package)."""
    override = os.environ.get("RERUN_CLI_PATH")
    if override:
        return Path(override)
    import rerun_cli  # deferred: start-up time (issue 19), loads rerun_cli only when used

    exe = Path(rerun_cli.__file__).resolve().parent / ("rerun.exe" if os.name == "nt" else "rerun")
    if not exe.is_file():
        raise FileNotFoundError(f"the rerun binary is missing at {exe}; reinstall rerun-sdk")
    return exe


def default_cache_dir() -> Path:
    """`MRLAB_CACHE_DIR`, else `$XDG_CACHE_HOME/mrlab`, else `~/.cache/mrlab`."""
    if os.environ.get("MRLAB_CACHE_DIR"):
        return Path(os.environ["MRLAB_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "mrlab"


def _complete(folder: Path) -> bool:
    manifest = folder / "manifest.json"
    if not manifest.is_file():
        return False
    try:
        sizes = json.loads(manifest.read_text())["sizes"]
    except (ValueError, KeyError):
        return False
    return all((folder / f).is_file() and (folder / f).stat().st_size == sizes.get(f, -1) for f in ASSET_FILES)


def viewer_assets_dir(cache_dir: Path | None = None, *, timeout_s: float = 60.0) -> Path:
    """Folder holding the web viewer's static files for the installed rerun-sdk
    (`re_viewer.js`, `re_viewer_bg.wasm`, `favicon.ico`): mount it as static files at
    the page's assets URL. Extracted on first use (a few seconds), then reused."""
    folder = Path(cache_dir or default_cache_dir()) / f"rerun-web-viewer-{rr.__version__}"
    if not _complete(folder):
        extract_viewer_assets(folder, timeout_s=timeout_s)
    return folder


def extract_viewer_assets(dest: Path, *, timeout_s: float = 60.0) -> Path:
    """Fetch the viewer files from `rerun --serve-web` on loopback into `dest`
    (atomically: a temp folder renamed into place). ViewerUnavailable if the binary does not
    come up or serve them within `timeout_s`."""
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, RERUN_ANALYTICS="0", NO_COLOR="1")
    cmd = [str(rerun_binary()), "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", "0", "--port", "0"]
    with tempfile.TemporaryDirectory(dir=dest.parent, prefix=".viewer-") as tmp:
        log = Path(tmp) / "rerun.log"
        with open(log, "wb") as fh:
            proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env)
        try:
            port = _wait_for_port(proc, log, timeout_s)
            sizes = {}
            for name in ASSET_FILES:
                sizes[name] = _download(f"http://127.0.0.1:{port}/{name}", Path(tmp) / name, timeout_s)
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        log.unlink()
        manifest = {"rerun_sdk": rr.__version__, "source": " ".join(cmd[:2]), "sizes": sizes}
        (Path(tmp) / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
        staged = dest.with_name(dest.name + f".{os.getpid()}.new")
        shutil.copytree(tmp, staged)
    if dest.exists():
        shutil.rmtree(dest, ignore_errors=True)
    try:
        os.replace(staged, dest)
    except OSError:  # another process published it first
        shutil.rmtree(staged, ignore_errors=True)
        if not _complete(dest):
            raise
    return dest


def _wait_for_port(proc: subprocess.Popen, log: Path, timeout_s: float) -> int:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = _HOSTING.search(_ANSI.sub("", log.read_text(errors="replace")))
        if m:
            return int(m.group(1))
        if proc.poll() is not None:
            raise ViewerUnavailable(f"rerun --serve-web exited with {proc.returncode}: {log.read_text(errors='replace')[-500:]}")
        time.sleep(0.05)
    raise ViewerUnavailable(f"rerun --serve-web did not host the web viewer within {timeout_s} s")


def _download(url: str, out: Path, timeout_s: float) -> int:
    try:
        with urllib.request.urlopen(url, timeout=timeout_s) as resp, open(out, "wb") as fh:
            shutil.copyfileobj(resp, fh, 1 << 20)
    except urllib.error.URLError as exc:
        raise ViewerUnavailable(f"could not fetch {url} from rerun --serve-web: {exc}") from None
    size = out.stat().st_size
    if size == 0:
        raise ViewerUnavailable(f"{url} from rerun --serve-web was empty")
    return size


_PAGE = """<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1.0, user-scalable=no">
<meta http-equiv="Content-Security-Policy" content="connect-src {connect}">
<title>{title}</title>
<link rel="icon" href="{assets}favicon.ico">
<style>
html, body {{ margin: 0; padding: 0; width: 100%; height: 100%; overflow: hidden; background: #0d1011; }}
canvas {{ position: absolute; top: 0; left: 0; width: 100%; height: 100%; }}
#status {{ position: absolute; top: 45%; width: 100%; text-align: center; color: #cad8de; font: 14px sans-serif; }}
</style>
</head>
<body>
<canvas id="rerun_canvas"></canvas>
<div id="status">Loading the Rerun viewer...</div>
<script>delete WebAssembly.instantiateStreaming;</script>
<script src="{assets}re_viewer.js"></script>
<script>
(function () {{
  const status = document.getElementById("status");
  const config = {config};
  const urls = config.urls.map((u) => new URL(u, window.location.href).href);
  function fail(err) {{ status.textContent = "The viewer failed to start: " + err; document.title = "error"; }}
  wasm_bindgen({{ module_or_path: new URL("{assets}re_viewer_bg.wasm", window.location.href).href }})
    .then(() => {{
      const handle = new wasm_bindgen.WebHandle({{
        url: urls, hide_welcome_screen: true, persist: false, enable_history: false, notebook: true,
        render_backend: config.renderer,
      }});
      return handle.start(document.getElementById("rerun_canvas")).then(() => {{
        status.remove();
        window.rerun_handle = handle;
        document.body.dataset.viewer = "started";
      }});
    }})
    .catch(fail);
}})();
</script>
</body>
</html>
"""


def viewer_page(rrd_url: str, *, assets_url: str = DEFAULT_ASSETS_URL, blueprint_url: str | None = None,
                title: str = "mrlab replay", renderer: str | None = None) -> str:
    """HTML of a page that opens `rrd_url` (absolute or relative to the page) in the
    web viewer loaded from `assets_url` (where `viewer_assets_dir()` is mounted).
    `blueprint_url` optionally adds an .rbl; `renderer` forces 'webgl' or 'webgpu'."""
    if not rrd_url or any(c in rrd_url for c in "\n\r\"'<>"):
        raise ValueError(f"rrd_url must be a plain URL, got {rrd_url!r}")
    if not assets_url.endswith("/") or any(c in assets_url for c in "\n\r\"'<>"):
        raise ValueError(f"assets_url must be a plain URL ending in '/', got {assets_url!r}")
    if renderer not in (None, "webgl", "webgpu"):
        raise ValueError(f"renderer must be None, 'webgl' or 'webgpu', got {renderer!r}")
    urls = [rrd_url] + ([blueprint_url] if blueprint_url else [])
    config = json.dumps({"urls": urls, "renderer": renderer}).replace("<", "\\u003c")
    # The viewer phones home (analytics, a GitHub release check) and has no switch for
    # it on the web: the page's CSP lets it reach only this origin and the data's.
    origins = sorted({f"{u.scheme}://{u.netloc}" for u in map(urlsplit, urls + [assets_url]) if u.scheme and u.netloc})
    connect = " ".join(["'self'", *origins, "blob:", "data:"])
    return _PAGE.format(title=html.escape(title), assets=assets_url, config=config, connect=connect)
