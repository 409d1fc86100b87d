"""Typed dependencies: the services, the caller's token, and scope guards."""

from __future__ import annotations

from typing import Annotated, Callable

from fastapi import Depends, Header, Request

from mrlab.service import Services
from mrlab.store.catalog.models import Token
from mrlab.store.catalog.tokens import authenticate, require, require_any


def get_services(request: Request) -> Services:
    return request.app.state.services


ServicesDep = Annotated[Services, Depends(get_services)]


def get_token(services: ServicesDep, authorization: Annotated[str | None, Header()] = None) -> Token:
    return authenticate(services.catalog, authorization)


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
