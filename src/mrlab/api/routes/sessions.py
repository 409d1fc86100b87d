"""Live sessions: start, watch, command, stop. Driving needs the `drive` scope; watching
needs `read`. The WebSocket streams decimated samples out and takes commands and the
operator's heartbeat in."""

from __future__ import annotations

import asyncio
import contextlib

from fastapi import APIRouter, Query, WebSocket, WebSocketDisconnect, status
from pydantic import ValidationError
from starlette.concurrency import run_in_threadpool

from mrlab.api.deps import DriveToken, ServicesDep, WatchToken
from mrlab.api.problem_types import status_of
from mrlab.errors import MrlabError, NotFound
from mrlab.session.messages import Command, ModeSpec, SessionInfo, SessionRequest
from mrlab.store.catalog.tokens import authenticate, live_token, require_any

router = APIRouter(prefix="/api/v1/sessions", tags=["sessions"])

# An open WebSocket re-checks its token this often: a revoked token loses its stream and
# its commands within this (the REST routes check on every request).
TOKEN_RECHECK_S = 0.25
CLOSE_REVOKED = 4401


@router.post("", response_model=SessionInfo, status_code=status.HTTP_201_CREATED)
async def start(body: SessionRequest, services: ServicesDep, token: DriveToken) -> SessionInfo:
    if body.operator is None:
        body = body.model_copy(update={"operator": token.name})
    return await run_in_threadpool(services.sessions.start, body)


@router.get("", response_model=list[SessionInfo])
def list_sessions(services: ServicesDep, _: WatchToken) -> list[SessionInfo]:
    return services.sessions.list()


@router.get("/{session_id}", response_model=SessionInfo)
def get_session(session_id: str, services: ServicesDep, _: WatchToken) -> SessionInfo:
    return services.sessions.get(session_id)


@router.post("/{session_id}/mode", response_model=SessionInfo)
def set_mode(session_id: str, body: ModeSpec, services: ServicesDep, _: DriveToken) -> SessionInfo:
    return services.sessions.set_mode(session_id, body)


@router.post("/{session_id}/command", status_code=status.HTTP_204_NO_CONTENT)
def command(session_id: str, body: Command, services: ServicesDep, _: DriveToken) -> None:
    services.sessions.command(session_id, body)


@router.post("/{session_id}/heartbeat", status_code=status.HTTP_204_NO_CONTENT)
def heartbeat(session_id: str, services: ServicesDep, _: DriveToken) -> None:
    services.sessions.heartbeat(session_id)


@router.post("/{session_id}/stop", response_model=SessionInfo)
async def stop(session_id: str, services: ServicesDep, _: DriveToken) -> SessionInfo:
    return await run_in_threadpool(services.sessions.stop, session_id)


@router.post("/{session_id}/estop", response_model=SessionInfo)
async def estop(session_id: str, services: ServicesDep, _: DriveToken) -> SessionInfo:
    return await run_in_threadpool(services.sessions.estop, session_id)


@router.get("/{session_id}/run", responses={200: {"description": "The run the finished session became"}})
def session_run(session_id: str, services: ServicesDep, _: WatchToken) -> dict:
    run_id = services.run_of_session(session_id)
    if run_id is None:
        raise NotFound(f"session {session_id!r} has not become a run (yet)")
    return {"session_id": session_id, "run_id": run_id, "links": {"run": f"/api/v1/runs/{run_id}"}}


@router.websocket("/{session_id}/stream")
async def stream(websocket: WebSocket, session_id: str, token: str | None = Query(None),
                 rate_hz: float = Query(20.0, gt=0, le=100), points_hz: float = Query(100.0, gt=0, le=1000)) -> None:
    """Out: {"type": "samples"|"end"|"error"|"ack", ...}; in: {"type": "heartbeat"},
    {"type": "command", "command": {...}}, {"type": "mode", "mode": {...}}. The token
    comes as `Authorization: Bearer` or `?token=` (browsers cannot set headers)."""
    services = websocket.app.state.services
    header = websocket.headers.get("authorization") or (f"Bearer {token}" if token else None)
    try:
        tok = authenticate(services.catalog, header)
        require_any(tok, ("read", "drive"))
        services.sessions.get(session_id)
    except MrlabError as exc:
        code = status_of(exc)
        await websocket.close(code=4401 if code == 401 else 4403 if code == 403 else 4404,
                              reason=exc.detail[:120])
        return
    can_drive = "drive" in tok.scopes.split(",") or "admin" in tok.scopes.split(",")
    await websocket.accept()

    revoked = asyncio.Event()

    async def still_valid() -> bool:
        try:
            await run_in_threadpool(live_token, services.catalog, tok.id)
            return True
        except MrlabError:
            return False

    async def watch() -> None:
        """Close the socket once the token is revoked (or removed)."""
        while await still_valid():
            await asyncio.sleep(TOKEN_RECHECK_S)
        revoked.set()  # from here the other tasks' send/receive errors are this close's
        with contextlib.suppress(RuntimeError, WebSocketDisconnect):
            await websocket.send_json({"type": "error", "of": "token", "detail": f"token {tok.name!r} was revoked"})
        with contextlib.suppress(RuntimeError):
            await websocket.close(code=CLOSE_REVOKED, reason="token revoked")

    async def pump() -> None:
        async for msg in services.sessions.stream(session_id, rate_hz=rate_hz, points_hz=points_hz):
            await websocket.send_json(msg)
            if msg.get("type") == "end":
                return

    async def listen() -> None:
        while True:
            msg = await websocket.receive_json()
            kind = msg.get("type") if isinstance(msg, dict) else None
            try:
                if kind not in ("heartbeat", "command", "mode"):
                    raise ValueError("message type must be heartbeat, command or mode")
                if not can_drive:
                    raise PermissionError(f"token {tok.name!r} lacks scope 'drive'")
                if not await still_valid():  # never act on a command of a revoked token
                    raise PermissionError(f"token {tok.name!r} was revoked")
                if kind == "heartbeat":
                    services.sessions.heartbeat(session_id)
                elif kind == "command":
                    services.sessions.command(session_id, Command(**msg.get("command", {})))
                else:
                    services.sessions.set_mode(session_id, ModeSpec(**msg.get("mode", {})))
                await websocket.send_json({"type": "ack", "of": kind})
            except (MrlabError, ValidationError, ValueError, PermissionError) as exc:
                detail = exc.detail if isinstance(exc, MrlabError) else str(exc)
                await websocket.send_json({"type": "error", "of": kind, "detail": detail[:500]})

    out = asyncio.create_task(pump())
    inp = asyncio.create_task(listen())
    guard = asyncio.create_task(watch())
    try:
        done, _ = await asyncio.wait({out, inp, guard}, return_when=asyncio.FIRST_COMPLETED)
        for task in done:
            failure = task.exception()
            if failure is not None and not isinstance(failure, WebSocketDisconnect) and not revoked.is_set():
                raise failure
    except WebSocketDisconnect:
        pass
    finally:
        for task in (out, inp, guard):
            task.cancel()
            with contextlib.suppress(BaseException):
                await task
        with contextlib.suppress(RuntimeError):
            await websocket.close()
