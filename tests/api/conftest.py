"""An app over a fresh data folder, with tokens of each scope."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from mrlab.api.app import create_app
from mrlab.services import Services
from mrlab.settings import Settings
from mrlab.store.catalog.tokens import create_token


@pytest.fixture
def settings(tmp_path) -> Settings:
    return Settings(data_dir=tmp_path / "data", background_ingest_bytes=50 * 1024**2, max_upload_bytes=200 * 1024**2,
                    auto_validate=False)


@pytest.fixture
def services(settings):
    svc = Services(settings)
    yield svc
    svc.shutdown()


@pytest.fixture
def client(services):
    with TestClient(create_app(services.settings, services)) as c:
        yield c


@pytest.fixture
def tokens(services) -> dict[str, dict[str, str]]:
    out = {}
    for name, scopes in {"admin": ["admin"], "rig": ["read", "upload"], "reader": ["read"], "driver": ["drive"]}.items():
        bearer, _ = create_token(services.catalog, name, scopes)
        out[name] = {"Authorization": f"Bearer {bearer}"}
    return out


@pytest.fixture
def auto_client(settings, tokens):
    """A client over services that validate every run when it lands."""
    settings.auto_validate = True
    svc = Services(settings)
    with TestClient(create_app(settings, svc)) as c:
        yield c
    svc.shutdown()
