"""The FastAPI application, built by `create_app(settings)`; no globals at import."""

from __future__ import annotations

import contextlib
import logging

from fastapi import Depends, FastAPI
from fastapi.middleware.cors import CORSMiddleware

from mrlab import __version__
from mrlab.api import problems, security, statuses
from mrlab.api.caching import Conditional
from mrlab.api.ratelimit import limiter_for
from mrlab.api.routes import (
    docs,
    foxglove,
    health,
    jobs,
    replay,
    reports,
    runs,
    sessions,
    simulations,
    tokens,
    twin,
    validation,
)
from mrlab.api.strict import reject_unknown_query
from mrlab.report import NightlyScheduler
from mrlab.services import Services
from mrlab.settings import Settings, get_settings

log = logging.getLogger(__name__)

DESCRIPTION = """Lab data system of the MR-safe hydrostatic master-slave needle robot.

Every route except `/health` needs `Authorization: Bearer <token>`; tokens carry scopes
read, upload, drive, admin (admin holds all). Browser pages (the run viewer, reports) take
`?token=` once and exchange it for a signed, expiring session cookie (HttpOnly,
SameSite=Strict, Secure over https) that only GET requests honour; no log line holds a
token. Errors are RFC 9457 problem details.
Units are SI (m, s, Pa, N, rad) unless a field name says otherwise."""


def create_app(settings: Settings | None = None, services: Services | None = None) -> FastAPI:
    """The app over `services` (built from `settings` if not given) with all routes."""
    settings = settings or (services.settings if services else get_settings())

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI):
        security.install_log_redaction()  # again: the server may have configured logging since
        own = app.state.services is None
        if own:
            app.state.services = Services(settings)
        svc: Services = app.state.services
        report = svc.startup()
        if report.anything:
            log.warning("start-up recovery: %s", report.as_dict())
        scheduler = None
        if settings.scheduler:

            scheduler = NightlyScheduler(svc, at=settings.scheduler_at)
            scheduler.start()
        try:
            yield
        finally:
            if scheduler is not None:
                scheduler.stop()
            if own:
                svc.shutdown()

    security.install_log_redaction()
    # /docs, /redoc and /openapi.json are routes of their own (api/routes/docs.py): behind the token, no CDN
    app = FastAPI(title="mrlab", version=__version__, description=DESCRIPTION, lifespan=lifespan,
                  docs_url=None, redoc_url=None, openapi_url=None, dependencies=[Depends(reject_unknown_query)])
    app.add_middleware(Conditional)  # HEAD, ETag / If-None-Match -> 304, Cache-Control (api/caching.py)
    app.add_middleware(security.SecurityHeaders)
    if settings.cors_origins:  # e.g. Foxglove's web app fetching a run's MCAP (Range requests)

        app.add_middleware(CORSMiddleware, allow_origins=[o.strip() for o in settings.cors_origins.split(",") if o.strip()],
                           allow_methods=["GET", "HEAD"], allow_headers=["Authorization", "Range"],
                           expose_headers=["Accept-Ranges", "Content-Range", "Content-Length", "Content-Disposition"])
    app.state.services = services
    app.state.upload_limiter = limiter_for(settings)
    problems.install(app)
    for module in (health, runs, replay, foxglove, validation, simulations, sessions, reports, jobs, tokens, docs, twin):
        app.include_router(module.router)
    generate = app.openapi

    def openapi() -> dict:  # every error status each route can answer, documented (api/statuses.py)
        if app.openapi_schema is None:
            app.openapi_schema = statuses.document(generate())
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
    return app
