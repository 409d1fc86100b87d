"""GET /health: the only route without a token. Each component (catalog, store) is
checked and reported on its own; 503 with Retry-After when one is down."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import JSONResponse

from mrlab import __version__
from mrlab.api.bodies import ComponentHealth, Health
from mrlab.api.deps import ServicesDep
from mrlab.errors import Unavailable
from mrlab.store.outage import outage

router = APIRouter(tags=["health"])
RETRY_AFTER_S = 5


def _check(probe) -> ComponentHealth:
    try:
        probe()
    except Exception as exc:  # health reports a component's failure, whatever it is
        down = exc if isinstance(exc, Unavailable) else outage(exc)
        reason = down.context.get("reason") if down is not None else f"{type(exc).__name__}: {exc}"
        return ComponentHealth(status="unavailable", detail=str(reason)[:300])
    return ComponentHealth(status="ok")


def _catalog_probe(services) -> None:
    services.catalog.ping()


@router.get("/health", response_model=Health, responses={503: {"model": Health, "description": "A component is down"}})
def health(services: ServicesDep):
    catalog = _check(lambda: _catalog_probe(services))
    store = _check(services.store.check)
    ok = catalog.status == "ok" and store.status == "ok"
    body = Health(status="ok" if ok else "unavailable", version=__version__,
                  catalog=services.catalog.engine.dialect.name, adapter=services.settings.adapter,
                  components={"catalog": catalog, "store": store})
    if ok:
        return body
    return JSONResponse(body.model_dump(mode="json"), status_code=503, headers={"Retry-After": str(RETRY_AFTER_S)})
