"""Tokens (admin scope): create, list, revoke. Secrets are shown once, stored hashed."""

from __future__ import annotations

from fastapi import APIRouter, status

from mrlab.api.bodies import TokenIn, TokenOut
from mrlab.api.deps import AdminToken, ServicesDep
from mrlab.errors import InvalidRequest
from mrlab.store.catalog.tokens import create_token, list_tokens, revoke_token

router = APIRouter(prefix="/api/v1/tokens", tags=["tokens"])


def _out(row, bearer: str | None = None) -> TokenOut:
    return TokenOut(id=row.id, name=row.name, scopes=row.scopes.split(","), created_at=row.created_at,
                    revoked_at=row.revoked_at, token=bearer)


@router.post("", response_model=TokenOut, status_code=status.HTTP_201_CREATED)
def create(body: TokenIn, services: ServicesDep, _: AdminToken) -> TokenOut:
    try:
        bearer, row = create_token(services.catalog, body.name, body.scopes)
    except ValueError as exc:
        raise InvalidRequest(str(exc), field="scopes") from None
    return _out(row, bearer)


@router.get("", response_model=list[TokenOut])
def list_all(services: ServicesDep, _: AdminToken) -> list[TokenOut]:
    return [_out(r) for r in list_tokens(services.catalog)]


@router.delete("/{token_id}", status_code=status.HTTP_204_NO_CONTENT)
def revoke(token_id: str, services: ServicesDep, _: AdminToken) -> None:
    revoke_token(services.catalog, token_id)
