"""Replay in Rerun: a run's `.rrd` (cached), its dashboard blueprint, and a page with
Rerun's web viewer served by the service itself (no CDN) that opens the run."""

from __future__ import annotations

import gzip
import os
import shutil
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal
from urllib.parse import urlencode

from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import FileResponse, HTMLResponse, RedirectResponse, Response

from mrlab.api import tickets
from mrlab.api.deps import BearerHeader, PageToken, ReadToken, ServicesDep, get_token
from mrlab.api.objectfile import LocalFileResponse
from mrlab.errors import NotFound
from mrlab.kinds import KINDS
from mrlab.services import Services
from mrlab.services.replays import rrd_path, run_files
from mrlab.store.catalog.runs import get_run
from mrlab.store.catalog.tables import Token
from mrlab.store.catalog.tokens import live_token, require

router = APIRouter(tags=["replay"])

if TYPE_CHECKING:
    _Kind = str
else:  # a Literal of the kinds at run time: the OpenAPI schema's enum
    _Kind = Literal[tuple(KINDS)]
KindQuery = Annotated[_Kind | None, Query(description="Dashboard to use (default: the run's kind)")]
CompareQuery = Annotated[str | None, Query(max_length=64, pattern=r"^[A-Za-z0-9][A-Za-z0-9_-]*$",
                                           description="A second run shown in the same recording")]
RRD_MEDIA = "application/x-rerun-rrd"
ASSET_MEDIA = {".js": "text/javascript", ".wasm": "application/wasm", ".ico": "image/x-icon"}


def _resource(run_id: str, kind: str | None, compare: str | None) -> str:
    """What a viewer ticket opens: one recording of one run, dashboard and comparison."""
    return f"rrd|{run_id}|{kind or ''}|{compare or ''}"


def recording_token(request: Request, services: ServicesDep, _credentials: BearerHeader = None,
                    ticket: Annotated[str | None, Query(max_length=200, description=(
                        "Signed ticket the viewer page puts in its recording URL (instead of the token)"))] = None) -> Token:
    """A read-scope token from the header or cookie, or from the ticket of a viewer page
    for exactly this recording (the token behind it must still be live)."""
    if ticket is not None:
        q = request.query_params
        resource = _resource(request.path_params["run_id"], q.get("kind"), q.get("compare"))
        row = live_token(services.catalog, tickets.check(services.ticket_key, ticket, resource))
    else:
        row = get_token(request, services)
    require(row, "read")
    return row


RecordingToken = Annotated[Token, Depends(recording_token)]


@router.get("/api/v1/runs/{run_id}/rrd", response_class=FileResponse,
            responses={200: {"content": {RRD_MEDIA: {}}}})
@router.get("/api/v1/runs/{run_id}/recording.rrd", response_class=FileResponse, summary="Rrd (for the web viewer)",
            responses={200: {"content": {RRD_MEDIA: {}}}}, description="The same as `/rrd`, under a name ending in "
            "`.rrd`: Rerun's web viewer recognises a recording URL by that suffix.")
def rrd(run_id: str, services: ServicesDep, _: RecordingToken, kind: KindQuery = None,
        compare: CompareQuery = None) -> FileResponse:
    """The run as a Rerun recording with its dashboard, exported on first request and
    cached by run, verdicts and blueprint version. Open it with `rerun FILE`. A digital
    twin's recording shows the real run, the twin and their difference (real - twin)."""
    path = rrd_path(services, run_id, kind, compare)
    name = f"{run_id}-vs-{compare}.rrd" if compare else f"{run_id}.rrd"
    return LocalFileResponse(path, media_type=RRD_MEDIA, filename=name)


@router.get("/api/v1/runs/{run_id}/blueprint.rbl", response_class=FileResponse,
            responses={200: {"content": {"application/octet-stream": {}}}})
def blueprint(run_id: str, services: ServicesDep, _: ReadToken, kind: KindQuery = None) -> FileResponse:
    """The dashboard blueprint (.rbl) of the run's kind, to load beside an .rrd or MCAP."""
    from mrlab.replay.blueprints import (  # deferred: start-up time (issue 19), loads rerun only when a viewer or blueprint is asked
        BLUEPRINT_VERSION,
        blueprint_rbl,
    )

    run_kind = run_files(services, run_id)[2]
    kind = kind or run_kind
    out = services.settings.data_dir / "cache" / "blueprints" / f"{kind}.bp{BLUEPRINT_VERSION}.rbl"
    if not out.is_file():
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(f".{out.name}.tmp")
        blueprint_rbl(kind, tmp)
        tmp.replace(out)
    return FileResponse(out, media_type="application/octet-stream", filename=f"{kind}.rbl")


@router.get("/api/v1/runs/{run_id}/viewer", response_class=HTMLResponse,
            responses={303: {"description": "Token cookie set; the same page without ?token="}})
def viewer(run_id: str, services: ServicesDep, auth: PageToken, kind: KindQuery = None,
           compare: CompareQuery = None) -> Response:
    """A page with Rerun's web viewer (served from this service) opening the run. In a
    browser, open it once with `?token=...`: the token is kept in an HttpOnly cookie."""
    if isinstance(auth, RedirectResponse):
        return auth
    return _viewer_page(run_id, services, auth, kind, compare)


def _viewer_page(run_id: str, services: Services, token: Token, kind: str | None, compare: str | None) -> HTMLResponse:
    from mrlab.replay.viewer import (
        viewer_page,  # deferred: start-up time (issue 19), loads rerun only when a viewer or blueprint is asked
    )

    with services.catalog.session() as s:
        get_run(s, run_id)
        if compare:
            get_run(s, compare)
    ticket = tickets.issue(services.ticket_key, token.id, _resource(run_id, kind, compare))
    query = urlencode({k: v for k, v in (("kind", kind), ("compare", compare), ("ticket", ticket)) if v})
    url = f"/api/v1/runs/{run_id}/recording.rrd?{query}"
    title = f"mrlab: {run_id}" + (f" vs {compare}" if compare else "")
    return HTMLResponse(viewer_page(url, assets_url="/viewer/assets/", title=title))


@router.get("/viewer/assets/{name}", response_class=FileResponse,
            responses={200: {"content": {"text/javascript": {}, "application/wasm": {}}}})
def viewer_asset(name: str, request: Request, services: ServicesDep, _: ReadToken) -> FileResponse:
    """The web viewer's files, extracted once from the installed rerun-sdk; gzip-encoded
    (compressed once, kept beside them) for a client that accepts it: the 43 MB wasm
    goes out as ~11 MB."""
    from mrlab.replay.viewer import (  # deferred: start-up time (issue 19), loads rerun only when a viewer or blueprint is asked
        ASSET_FILES,
        viewer_assets_dir,
    )

    if name not in ASSET_FILES:
        raise NotFound(f"no viewer asset {name!r}; assets: {', '.join(ASSET_FILES)}")
    path = viewer_assets_dir() / name
    headers = {"Cache-Control": "private, max-age=86400", "Vary": "Accept-Encoding"}
    if accepts_gzip(request.headers.get("accept-encoding", "")) and path.suffix in (".js", ".wasm"):
        gz = await_gzip(path)
        return FileResponse(gz, media_type=ASSET_MEDIA[path.suffix], headers={**headers, "Content-Encoding": "gzip"})
    return FileResponse(path, media_type=ASSET_MEDIA[path.suffix], headers=headers)


def accepts_gzip(accept_encoding: str) -> bool:
    """True when Accept-Encoding lists gzip (or *) without q=0."""
    for part in accept_encoding.lower().split(","):
        coding, _, params = part.strip().partition(";")
        if coding.strip() in ("gzip", "*"):
            q = params.strip().removeprefix("q=")
            try:
                return not params or float(q) > 0
            except ValueError:
                return False
    return False


def await_gzip(path: Path) -> Path:
    """`path.gz` beside `path`, written once (atomically) and rewritten when `path` changes."""

    gz = path.with_name(path.name + ".gz")
    if gz.is_file() and gz.stat().st_mtime >= path.stat().st_mtime:
        return gz
    tmp = gz.with_name(f".{gz.name}.{os.getpid()}.part")
    with open(path, "rb") as src, gzip.open(tmp, "wb", compresslevel=6) as dst:
        shutil.copyfileobj(src, dst, 1 << 20)
    tmp.replace(gz)
    return gz
