"""GET /health: the only route without a token."""

from __future__ import annotations

from fastapi import APIRouter
from sqlalchemy import text

from mrlab import __version__
from mrlab.api.deps import ServicesDep
from mrlab.api.models import Health

router = APIRouter(tags=["health"])


@router.get("/health", response_model=Health)
def health(services: ServicesDep) -> Health:
    with services.catalog.engine.connect() as conn:
        conn.execute(text("SELECT 1"))
    return Health(status="ok", version=__version__, catalog=services.catalog.engine.dialect.name,
                  adapter=services.settings.adapter)
