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
SECRET = "hunter2-not-for-tasks"


def _listening(pids: set[int]) -> list[tuple[int, str, int]]:
    out = []
    for c in psutil.net_connections(kind="inet"):
        if c.pid in pids and c.status == psutil.CONN_LISTEN:
            out.append((c.pid, c.laddr.ip, c.laddr.port))
    return out


def test_dask_local_on_loopback_with_no_catalog_secret_in_tasks(tmp_path, empty_pg, monkeypatch, caplog):
    """The nightly on dask-local against a catalog URL with a password: the cluster listens
    on 127.0.0.1 only; no task's arguments (pickled, as they go over the Dask connection)
    and no log line hold the password; the workers get the URL from their environment
    and validate every run."""
    import logging
    import pickle

    import distributed

    from mrlab.report.executor import make_executor, worker_catalog_url
    from mrlab.services import Services
    from mrlab.settings import Settings
    from tests.helpers import bench_csv

    secret_url = empty_pg.replace("postgres@", f"postgres:{SECRET}@", 1)  # trust auth: accepted, and a secret to find
    assert SECRET in secret_url
    svc = Services(Settings(data_dir=tmp_path / "data", database_url=secret_url, nightly_executor="dask-local",
                            auto_validate=False))
    src = tmp_path / "run.csv"
    src.write_bytes(bench_csv(1500, seed=3))
    rid = svc.ingestor.ingest(svc.ingestor.accept_path(src), _meta()).run_id
    sent: list[bytes] = []
    real_submit = distributed.Client.submit

    def submit(self, fn, *args, **kw):
        sent.append(pickle.dumps((fn, args, kw)))
        return real_submit(self, fn, *args, **kw)

    monkeypatch.setattr(distributed.Client, "submit", submit)
    caplog.set_level(logging.DEBUG)
    ex = make_executor(svc, 1)
    try:
        outs = list(ex.validate_many([rid], None))
        assert [(o.run_id, o.error) for o in outs] == [(rid, None)] and outs[0].status is not None
        assert sent and all(SECRET.encode() not in a for a in sent)
        me = psutil.Process()
        socks = _listening({me.pid} | {p.pid for p in me.children(recursive=True)})
        assert socks and {ip for _, ip, _ in socks} == {"127.0.0.1"}, socks
        got = real_submit(ex.client, worker_catalog_url, ex.config.catalog_url, pure=False).result(timeout=60)
        assert got == secret_url  # from the worker's environment, not from the task
    finally:
        ex.close()
        svc.shutdown()
    assert SECRET not in caplog.text


def test_worker_config_strips_the_password(monkeypatch, tmp_path):
    """What a task carries has no password; a worker takes the full URL from its local
    pool's initializer or its own MRLAB_DATABASE_URL when that names the same database,
    and otherwise opens the password-free URL (libpq then reads PGPASSWORD)."""
    import pickle

    from mrlab.report import executor as ex

    full = f"postgresql+psycopg://mrlab:{SECRET}@db.lab:5432/mrlab"
    cfg = ex.WorkerConfig(full, str(tmp_path), "s3://b/p")
    assert cfg.catalog_url == "postgresql+psycopg://mrlab@db.lab:5432/mrlab"
    assert SECRET.encode() not in pickle.dumps(cfg) and SECRET not in repr(cfg)
    pool = ex.ProcessPoolValidationExecutor(full, tmp_path, workers=2)
    assert SECRET not in pool.config.catalog_url
    monkeypatch.delenv("MRLAB_DATABASE_URL", raising=False)
    monkeypatch.delenv("MRLAB_CONFIG_FILE", raising=False)
    assert ex.worker_catalog_url(cfg.catalog_url) == cfg.catalog_url  # PGPASSWORD / .pgpass then
    monkeypatch.setenv("MRLAB_DATABASE_URL", full.replace("db.lab", "other.lab"))
    assert ex.worker_catalog_url(cfg.catalog_url) == cfg.catalog_url  # another database: not used
    monkeypatch.setenv("MRLAB_DATABASE_URL", full)
    assert ex.worker_catalog_url(cfg.catalog_url) == full
    monkeypatch.delenv("MRLAB_DATABASE_URL")
    monkeypatch.setattr(ex, "_SECRET_URLS", {})
    monkeypatch.setattr(ex, "_validator_for", lambda config: None)
    ex._init_worker(cfg, full)  # a local pool's child
    assert ex.worker_catalog_url(cfg.catalog_url) == full
    assert ex.without_password("sqlite:////x/c.sqlite") == "sqlite:////x/c.sqlite"


def _meta():
    from mrlab.ingest.meta import RunMeta

    return RunMeta(rig="rig-a", kind="staircase")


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
