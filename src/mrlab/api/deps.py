"""Typed dependencies: the services, the caller's token, and scope guards."""

from __future__ import annotations

from typing import Annotated, Callable

from fastapi import Depends, Header, Query, Request
from fastapi.responses import RedirectResponse

from mrlab.service import Services
from mrlab.store.catalog.models import Token
from mrlab.store.catalog.tokens import authenticate, require, require_any


def get_services(request: Request) -> Services:
    return request.app.state.services


ServicesDep = Annotated[Services, Depends(get_services)]


TOKEN_COOKIE = "mrlab_token"


def get_token(request: Request, services: ServicesDep, authorization: Annotated[str | None, Header()] = None) -> Token:
    """The bearer token of the header; for GET/HEAD also of the `mrlab_token` cookie that
    a browser page set (viewer, reports), never for writes (no cross-site requests)."""
    if authorization is None and request.method in ("GET", "HEAD"):
        cookie = request.cookies.get(TOKEN_COOKIE)
        if cookie:
            authorization = f"Bearer {cookie}"
    return authenticate(services.catalog, authorization)


def page_token(request: Request, services: ServicesDep, authorization: Annotated[str | None, Header()] = None,
               token: Annotated[str | None, Query(max_length=200, description=(
                   "For a browser: the bearer token, kept in an HttpOnly cookie for this site, "
                   "then removed from the address by a redirect"))] = None) -> Token | RedirectResponse:
    """A read-scope token for a browser page (header or cookie), or, when the page is
    opened with `?token=`, a redirect to it without the token that sets the cookie."""
    if token is not None:
        row = authenticate(services.catalog, f"Bearer {token}")
        require(row, "read")
        resp = RedirectResponse(str(request.url.remove_query_params("token")), status_code=303)
        resp.set_cookie(TOKEN_COOKIE, token, httponly=True, samesite="strict", path="/")
        return resp
    row = get_token(request, services, authorization)
    require(row, "read")
    return row


PageToken = Annotated[Token | RedirectResponse, Depends(page_token)]


def scope(name: str) -> Callable[..., Token]:
    """A dependency that admits tokens holding `name` (or admin)."""

    def guard(token: Annotated[Token, Depends(get_token)]) -> Token:
        require(token, name)
        return token

    guard.__name__ = f"require_{name}"
    return guard


def any_scope(*names: str) -> Callable[..., Token]:
    """A dependency that admits tokens holding any of `names` (or admin)."""

    def guard(token: Annotated[Token, Depends(get_token)]) -> Token:
        require_any(token, names)
        return token

    guard.__name__ = "require_" + "_or_".join(names)
    return guard


ReadToken = Annotated[Token, Depends(scope("read"))]
WatchToken = Annotated[Token, Depends(any_scope("read", "drive"))]  # an operator sees what it drives
UploadToken = Annotated[Token, Depends(scope("upload"))]
DriveToken = Annotated[Token, Depends(scope("drive"))]
AdminToken = Annotated[Token, Depends(scope("admin"))]
