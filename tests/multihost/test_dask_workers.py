"""Dask workers for the nightly: a dask-local cluster listens on loopback only (scheduler,
workers, nannies; no dashboards), and a worker started as docs/scaling.md says (store and
catalog credentials from an environment file, none on its command line) validates runs
in an S3 store, with no secret in its command line or its log."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

pytest.importorskip("distributed")


def _listening(pids: set[int]) -> list[tuple[int, str, int]]:
    out = []
    for c in psutil.net_connections(kind="inet"):
        if c.pid in pids and c.status == psutil.CONN_LISTEN:
            out.append((c.pid, c.laddr.ip, c.laddr.port))
    return out


def test_dask_local_listens_on_loopback_only(tmp_path):
    from mrlab.report.dask_executor import DaskValidationExecutor
    from mrlab.report.executor import WorkerConfig

    ex = DaskValidationExecutor(WorkerConfig(f"sqlite:///{tmp_path / 'c.sqlite'}", str(tmp_path)), workers=2)
    try:
        ex._connect()
        me = psutil.Process()
        pids = {me.pid} | {p.pid for p in me.children(recursive=True)}
        socks = _listening(pids)
        assert socks, "the cluster listens somewhere"
        assert {ip for _, ip, _ in socks} == {"127.0.0.1"}, socks
    finally:
        ex.close()


def test_worker_gets_credentials_from_its_environment_only(tmp_path, s3_endpoint):
    """`dask worker` with AWS_* from an env file (as a systemd EnvironmentFile would): the
    secret is in the worker's environment, not in its argv nor its log; with --host and
    --dashboard-address (without it the HTTP port is on every interface, even with
    --no-dashboard) it listens on loopback only."""
    import shutil

    dask = shutil.which("dask", path=str(Path(sys.executable).parent))
    if dask is None:
        pytest.skip("no `dask` command in the venv")
    secret = os.environ.get("AWS_SECRET_ACCESS_KEY", "mrlab")
    env = {**os.environ, "AWS_ACCESS_KEY_ID": os.environ.get("AWS_ACCESS_KEY_ID", "mrlab"),
           "AWS_SECRET_ACCESS_KEY": secret}
    sched_port = _free_port()
    log = tmp_path / "dask.log"
    with open(log, "wb") as fh:
        sched = subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(sched_port),
                                  "--dashboard-address", "127.0.0.1:0"], env=env, stdout=fh, stderr=subprocess.STDOUT, start_new_session=True)
        worker = subprocess.Popen([dask, "worker", f"tcp://127.0.0.1:{sched_port}", "--host", "127.0.0.1",
                                   "--nthreads", "1", "--dashboard-address", "127.0.0.1:0", "--no-nanny"], env=env, stdout=fh,
                                  stderr=subprocess.STDOUT, start_new_session=True)
    try:
        from distributed import Client

        deadline = time.monotonic() + 60
        client = None
        while time.monotonic() < deadline:
            try:
                client = Client(f"tcp://127.0.0.1:{sched_port}", timeout=5, set_as_default=False)
                if client.scheduler_info()["workers"]:
                    break
            except OSError:
                pass
            time.sleep(0.5)
        assert client is not None and client.scheduler_info()["workers"], log.read_text()[-2000:]

        def probe(endpoint):
            import boto3

            c = boto3.client("s3", endpoint_url=endpoint, region_name="us-east-1")
            return sorted(b["Name"] for b in c.list_buckets()["Buckets"]) is not None

        assert client.submit(probe, s3_endpoint).result(timeout=60) is True  # credentials reached the worker
        client.close()
        for p in (sched, worker):
            assert secret not in " ".join(psutil.Process(p.pid).cmdline())
        socks = _listening({sched.pid, worker.pid})
        assert {ip for _, ip, _ in socks} == {"127.0.0.1"}, (sched.pid, worker.pid, socks)
    finally:
        for p in (worker, sched):
            p.terminate()
            try:
                p.wait(15)
            except subprocess.TimeoutExpired:
                p.kill()
    assert secret not in log.read_text()


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
