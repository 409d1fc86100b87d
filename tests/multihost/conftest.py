"""Two service hosts on one PostgreSQL catalog and one SeaweedFS bucket, in this process,
each reaching both through a cuttable TCP forwarder (tests/multihost/proxy.py), so a
test can stop PostgreSQL or S3 for one host mid-request. Skipped with the reason when the
PostgreSQL or SeaweedFS binaries are absent."""

from __future__ import annotations

import uuid
from dataclasses import dataclass
from urllib.parse import urlparse

import pytest

SECRET = "multihost-shared-secret-key-0123456789"


@dataclass
class Host:
    name: str
    services: object
    client: object
    s3_proxy: object
    pg_proxy: object


@pytest.fixture
def empty_pg(postgres_admin_url):
    if postgres_admin_url is None:
        pytest.skip("no PostgreSQL server binaries here (apt-get install postgresql)")
    from tests.pg import fresh_database

    return fresh_database(postgres_admin_url)


def _via(url: str, proxy_port: int) -> str:
    u = urlparse(url)
    return url.replace(f"{u.hostname}:{u.port}", f"127.0.0.1:{proxy_port}", 1)


@pytest.fixture
def hosts(tmp_path, s3_endpoint, empty_pg):
    """Hosts a and b (Services + TestClient), a bearer header for both, the store URL."""
    from fastapi.testclient import TestClient

    from mrlab.api.app import create_app
    from mrlab.services import Services
    from mrlab.settings import Settings
    from mrlab.store.catalog.tokens import create_token
    from mrlab.store.s3 import S3Store
    from tests.multihost.proxy import Cuttable

    bucket_url = f"s3://mrlab-test/h-{uuid.uuid4().hex[:8]}"
    S3Store(tmp_path / "setup", f"{bucket_url}?endpoint={s3_endpoint}").ensure_bucket()
    s3_port, pg = urlparse(s3_endpoint).port, urlparse(empty_pg)
    out, clients = [], []
    for name in ("a", "b"):
        s3p, pgp = Cuttable(("127.0.0.1", s3_port)), Cuttable((pg.hostname, pg.port))
        st = Settings(data_dir=tmp_path / name, database_url=_via(empty_pg, pgp.port),
                      store_url=f"{bucket_url}?endpoint=http://127.0.0.1:{s3p.port}", secret_key=SECRET,
                      auto_validate=False, upload_concurrency_per_token=16)
        svc = Services(st)
        client = TestClient(create_app(st, svc))
        client.__enter__()
        clients.append(client)
        out.append(Host(name, svc, client, s3p, pgp))
    bearer, _ = create_token(out[0].services.catalog, "multihost", ["read", "upload", "admin"])
    yield out, {"Authorization": f"Bearer {bearer}"}
    for h, c in zip(out, clients):
        h.s3_proxy.up()
        h.pg_proxy.up()
        c.__exit__(None, None, None)
        h.services.shutdown()
        h.s3_proxy.close()
        h.pg_proxy.close()

