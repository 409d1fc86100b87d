"""Service hosts as real processes (`mrlab serve`) on one PostgreSQL catalog and one
SeaweedFS bucket, each component behind a cuttable forwarder: start, kill -9, restart,
cut S3 or PostgreSQL; and the checks an operator would run afterwards (every
acknowledged upload is a run, the catalog and the bucket agree)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx

SECRET = "multihost-shared-secret-key-0123456789"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class ServiceHost:
    """One `mrlab serve` process with its own data folder (its local cache)."""

    name: str
    data_dir: Path
    env: dict[str, str]
    port: int = field(default_factory=free_port)
    proc: subprocess.Popen | None = None
    log: Path | None = None

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self, timeout_s: float = 90.0) -> None:
        self.log = self.data_dir.parent / f"{self.name}.log"
        env = {**self.env, "MRLAB_DATA_DIR": str(self.data_dir), "MRLAB_PORT": str(self.port),
               "MRLAB_HOST": "127.0.0.1", "MRLAB_HOST_ID": f"host-{self.name}"}
        fh = open(self.log, "ab")
        mrlab = Path(sys.executable).parent / "mrlab"
        self.proc = subprocess.Popen([str(mrlab), "serve"], env=env, stdout=fh,
                                     stderr=subprocess.STDOUT, start_new_session=True)
        fh.close()
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"host {self.name} exited: {self.log.read_text()[-3000:]}")
            try:
                if httpx.get(f"{self.url}/health", timeout=2).status_code in (200, 503):
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.3)
        raise RuntimeError(f"host {self.name} did not answer in {timeout_s} s: {self.log.read_text()[-3000:]}")

    def kill9(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(10)

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.kill9()


def mismatches(catalog_url: str, store_url: str, tmp: Path) -> list[str]:
    """Catalog rows whose bucket object is missing or differs (size; upload checksum),
    and run objects in the bucket no catalog row names."""
    from sqlalchemy import select

    from mrlab.store.catalog import Catalog
    from mrlab.store.catalog.tables import Run, Upload
    from mrlab.store.s3 import S3Store

    cat = Catalog(catalog_url, run_migrations=False)
    store = S3Store(tmp, store_url)
    bad = []
    with cat.session() as s:
        runs = {r.mcap_path: r.mcap_bytes for r in s.scalars(select(Run))}
        ups = {u.path: (u.sha256, u.size_bytes) for u in s.scalars(select(Upload))}
    cat.dispose()
    for key, size in runs.items():
        got = store.stored_sha256(key)
        if got is None or got[1] != size:
            bad.append(f"{key}: catalog {size} B, bucket {got}")
    for key, want in ups.items():
        if store.stored_sha256(key) != want:
            bad.append(f"{key}: catalog {want}, bucket {store.stored_sha256(key)}")
    for key in store.bucket_keys("runs"):
        if key.endswith(".mcap") and key not in runs:
            bad.append(f"{key}: in the bucket, no catalog row")
    return bad
