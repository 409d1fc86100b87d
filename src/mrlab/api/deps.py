"""Typed dependencies: the services, the caller's token, and scope guards."""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated

from fastapi import Depends, Query, Request
from fastapi.responses import RedirectResponse
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from mrlab.api import tickets
from mrlab.services import Services
from mrlab.store.catalog.tables import Token
from mrlab.store.catalog.tokens import authenticate, live_token, require, require_any


def get_services(request: Request) -> Services:
    return request.app.state.services


ServicesDep = Annotated[Services, Depends(get_services)]


SESSION_COOKIE = "mrlab_session"


# documents the bearer scheme (OpenAPI securitySchemes, Swagger UI's Authorize); the header
# itself is read from the request, so a malformed one gets mrlab's own 401 problem details
bearer = HTTPBearer(auto_error=False, scheme_name="bearer",
                    description="A token from `mrlab token create` or POST /api/v1/tokens, with its scopes")
BearerHeader = Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)]


def get_token(request: Request, services: ServicesDep, _credentials: BearerHeader = None) -> Token:
    """The bearer token of the header; for GET/HEAD also the token behind the signed
    `mrlab_session` cookie that a browser page set (viewer, reports), never for writes
    (no cross-site requests). A revoked token's cookie stops working at once."""
    authorization = request.headers.get("authorization")
    if authorization is None and request.method in ("GET", "HEAD"):
        cookie = request.cookies.get(SESSION_COOKIE)
        if cookie:
            return live_token(services.catalog, tickets.check_session(services.ticket_key, cookie))
    return authenticate(services.catalog, authorization)


def session_cookie(request: Request, response, services: Services, token: Token) -> None:
    """Set the browser session cookie for `token` on `response`: a signed value naming the
    token with an expiry (not the bearer secret), HttpOnly, SameSite=Strict, `Max-Age`, and
    Secure when the page came over https (or `Settings.cookie_secure` says so)."""
    st = services.settings
    secure = st.cookie_secure if st.cookie_secure is not None else request.url.scheme == "https"
    value = tickets.issue_session(services.ticket_key, token.id, ttl_s=st.cookie_max_age_s)
    response.set_cookie(SESSION_COOKIE, value, max_age=st.cookie_max_age_s, httponly=True, samesite="strict",
                        secure=secure, path="/")


def page_token(request: Request, services: ServicesDep, _credentials: BearerHeader = None,
               token: Annotated[str | None, Query(max_length=200, description=(
                   "For a browser: the bearer token, kept in an HttpOnly cookie for this site, "
                   "then removed from the address by a redirect"))] = None) -> Token | RedirectResponse:
    """A read-scope token for a browser page (header or cookie), or, when the page is
    opened with `?token=`, a redirect to it without the token that sets the cookie."""
    if token is not None:
        row = authenticate(services.catalog, f"Bearer {token}")
        require(row, "read")
        resp = RedirectResponse(str(request.url.remove_query_params("token")), status_code=303)
        session_cookie(request, resp, services, row)
        return resp
    row = get_token(request, services)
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
