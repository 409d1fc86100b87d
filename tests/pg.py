"""A throwaway PostgreSQL server for the catalog suite.

`MRLAB_TEST_POSTGRES_URL` (an admin URL) wins; otherwise, when Debian's PostgreSQL
binaries are installed, a private cluster is initialised in a temp folder and started on
a free loopback port for the test session (as the `postgres` user when run as root)."""

from __future__ import annotations

import glob
import os
import shutil
import socket
import subprocess
import tempfile
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def _bin_dir() -> Path | None:
    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"))
    return Path(found[-1]).parent if found else None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def postgres_server() -> Iterator[str | None]:
    """Yield an admin SQLAlchemy URL, or None when no server can be had."""
    url = os.environ.get("MRLAB_TEST_POSTGRES_URL")
    if url:
        yield url
        return
    bindir = _bin_dir()
    if bindir is None:
        yield None
        return
    root = os.geteuid() == 0
    tmp = Path(tempfile.mkdtemp(prefix="mrlab-pg-"))
    data, sock = tmp / "data", tmp / "sock"
    sock.mkdir()
    if root:
        shutil.chown(tmp, "postgres")
        shutil.chown(sock, "postgres")
    as_pg = ["runuser", "-u", "postgres", "--"] if root else []
    port = _free_port()
    subprocess.run([*as_pg, str(bindir / "initdb"), "-D", str(data), "-A", "trust", "-U", "postgres", "--no-sync"],
                   check=True, capture_output=True)
    log = tmp / "log"
    subprocess.run([*as_pg, str(bindir / "pg_ctl"), "-D", str(data), "-l", str(log), "-w", "-o",
                    f"-p {port} -k {sock} -c listen_addresses=127.0.0.1 -c fsync=off", "start"],
                   check=True, capture_output=True)
    try:
        yield f"postgresql+psycopg://postgres@127.0.0.1:{port}/postgres"
    finally:
        subprocess.run([*as_pg, str(bindir / "pg_ctl"), "-D", str(data), "-m", "immediate", "stop"],
                       capture_output=True)
        shutil.rmtree(tmp, ignore_errors=True)


def fresh_database(admin_url: str) -> str:
    """Create an empty database on the server and return its URL."""
    from sqlalchemy import create_engine

    name = f"mrlab_{uuid.uuid4().hex[:12]}"
    eng = create_engine(admin_url, isolation_level="AUTOCOMMIT")
    for _ in range(50):
        try:
            with eng.connect() as c:
                c.exec_driver_sql(f'CREATE DATABASE "{name}"')
            break
        except Exception:  # server still starting
            time.sleep(0.1)
    eng.dispose()
    return admin_url.rsplit("/", 1)[0] + f"/{name}"
