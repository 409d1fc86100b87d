"""Foxglove: a run's layout per kind, and a signed (ticket) URL of its MCAP that
Foxglove's web app opens by URL (`ds=remote-file`), since it can send no bearer header.
CORS for the configured origins (`MRLAB_CORS_ORIGINS`) is set up in `api/app.py`."""

from __future__ import annotations

from typing import Annotated
from urllib.parse import urlencode

from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import JSONResponse

from mrlab.api import tickets
from mrlab.api.deps import BearerHeader, ReadToken, ServicesDep, get_token
from mrlab.errors import InvalidRequest
from mrlab.kinds import KINDS
from mrlab.store.catalog.runs import get_run
from mrlab.store.catalog.tables import Token
from mrlab.store.catalog.tokens import live_token, require

router = APIRouter(tags=["foxglove"])

FOXGLOVE_APP = "https://app.foxglove.dev/"


def mcap_resource(run_id: str, verdicts: bool, robot: bool) -> str:
    """What an MCAP ticket opens: one run's file with the given additions."""
    return f"mcap|{run_id}|{int(verdicts)}|{int(robot)}"


def _flag(value: str | None) -> bool:
    return str(value).lower() in ("1", "true", "yes", "on")


def mcap_token(request: Request, services: ServicesDep, _credentials: BearerHeader = None,
               ticket: Annotated[str | None, Query(max_length=200, description=(
                   "Signed ticket from GET /api/v1/runs/{run_id}/foxglove (instead of the token), for exactly "
                   "this run and these `verdicts`/`robot` values"))] = None) -> Token:
    """A read-scope token from the header or cookie, or from a ticket for this run's MCAP."""
    if ticket is not None:
        q = request.query_params
        resource = mcap_resource(request.path_params["run_id"], _flag(q.get("verdicts")), _flag(q.get("robot")))
        row = live_token(services.catalog, tickets.check(services.ticket_key, ticket, resource))
    else:
        row = get_token(request, services)
    require(row, "read")
    return row


McapToken = Annotated[Token, Depends(mcap_token)]


@router.get("/api/v1/runs/{run_id}/foxglove")
def foxglove_links(run_id: str, request: Request, services: ServicesDep, token: ReadToken,
                   verdicts: bool = Query(True, description="Add the verdicts channel"),
                   robot: bool = Query(True, description="Add the robot (/tf, /robot/scene)")) -> JSONResponse:
    """A signed URL of the run's MCAP (valid `expires_in_s`), the Foxglove web-app link
    that opens it, and the kind's layout to import. The URL carries a ticket, not the token."""
    with services.catalog.session() as s:
        get_run(s, run_id)
    ticket = tickets.issue(services.ticket_key, token.id, mcap_resource(run_id, verdicts, robot))
    base = str(request.base_url).rstrip("/")
    url = f"{base}/api/v1/runs/{run_id}/mcap?" + urlencode({"verdicts": str(verdicts).lower(), "robot": str(robot).lower(),
                                                              "ticket": ticket})
    return JSONResponse({"run_id": run_id, "mcap_url": url, "expires_in_s": tickets.TICKET_TTL_S,
                         "foxglove_url": FOXGLOVE_APP + "?" + urlencode({"ds": "remote-file", "ds.url": url}),
                         "layout_url": f"{base}/api/v1/runs/{run_id}/layout.json"})


@router.get("/api/v1/runs/{run_id}/layout.json")
def layout(run_id: str, services: ServicesDep, _: ReadToken,
           kind: Annotated[str | None, Query(description="Layout of this kind (default: the run's kind)")] = None) -> JSONResponse:
    """The Foxglove layout of the run's kind (the plots of its dashboard, the 3D robot, the
    event and verdict logs), to import in Foxglove beside the run's MCAP."""
    from mrlab.replay.foxglove_layout import (
        layout_for,  # deferred: start-up time (issue 19), loads pyarrow, rerun, scipy only when used
    )

    with services.catalog.session() as s:
        run_kind = get_run(s, run_id).kind
    if kind is not None and kind not in KINDS:
        raise InvalidRequest(f"unknown kind {kind!r}; known: {', '.join(KINDS)}", field="kind")
    kind = kind or (run_kind if run_kind in KINDS else "free")
    return JSONResponse(layout_for(kind), headers={"Content-Disposition": f'attachment; filename="{kind}.foxglove.json"'})
