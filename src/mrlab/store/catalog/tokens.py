"""Bearer tokens: per rig or person, with scopes, stored as a SHA-256 of the secret.

A token reads `mrlab_<id>_<secret>`: the id finds the row, the secret (32 random bytes)
is compared by hash in constant time. `admin` implies every other scope; `drive` (live
hardware) is never implied by `upload` or `read`.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from datetime import UTC, datetime

from sqlalchemy import select

from mrlab.errors import Conflict, Forbidden, NotFound, Unauthorized
from mrlab.store.catalog.db import Catalog
from mrlab.store.catalog.tables import Token

SCOPES = ("read", "upload", "drive", "admin")


def _hash(secret: str) -> str:
    return hashlib.sha256(secret.encode()).hexdigest()


def parse_scopes(scopes: str | list[str] | tuple[str, ...]) -> list[str]:
    """Validated, de-duplicated scopes from 'read,upload' or a list."""
    items = scopes.split(",") if isinstance(scopes, str) else list(scopes)
    out: list[str] = []
    for s in (x.strip() for x in items):
        if not s:
            continue
        if s not in SCOPES:
            raise ValueError(f"unknown scope {s!r}; scopes are {', '.join(SCOPES)}")
        if s not in out:
            out.append(s)
    if not out:
        raise ValueError("a token needs at least one scope")
    return out


def create_token(catalog: Catalog, name: str, scopes: str | list[str]) -> tuple[str, Token]:
    """A new token; returns (the bearer string, shown once, and its row)."""
    scope_list = parse_scopes(scopes)
    token_id = secrets.token_hex(6)
    secret = secrets.token_urlsafe(32)
    row = Token(id=token_id, name=name, scopes=",".join(scope_list), secret_sha256=_hash(secret))
    with catalog.session() as s:
        s.add(row)
    return f"mrlab_{token_id}_{secret}", row


def revoke_token(catalog: Catalog, token_id_or_name: str) -> list[str]:
    """Revoke by id, or every live token of that name; returns the revoked ids. Conflict
    if it would leave no live admin token (nobody could create or revoke tokens again)."""
    now = datetime.now(UTC)
    with catalog.session() as s:
        rows = s.scalars(
            select(Token).where(
                ((Token.id == token_id_or_name) | (Token.name == token_id_or_name)) & Token.revoked_at.is_(None)
            ).with_for_update()
        ).all()
        if not rows:
            raise NotFound(f"no live token with id or name {token_id_or_name!r}")
        ids = {r.id for r in rows}
        admins = [t for t in s.scalars(select(Token).where(Token.revoked_at.is_(None))).all()
                  if "admin" in t.scopes.split(",")]  # fmt: skip
        if admins and all(t.id in ids for t in admins):
            raise Conflict(f"token {token_id_or_name!r} is the last live admin token: create another admin token "
                           "before revoking it", token=token_id_or_name)  # fmt: skip
        for r in rows:
            r.revoked_at = now
        return [r.id for r in rows]


def list_tokens(catalog: Catalog) -> list[Token]:
    with catalog.session() as s:
        return list(s.scalars(select(Token).order_by(Token.created_at)).all())


def authenticate(catalog: Catalog, authorization: str | None) -> Token:
    """The live token of an `Authorization: Bearer ...` header, or Unauthorized."""
    if not authorization:
        raise Unauthorized("missing bearer token: send 'Authorization: Bearer mrlab_...'")
    scheme, _, value = authorization.partition(" ")
    if scheme.lower() != "bearer" or not value.startswith("mrlab_"):
        raise Unauthorized("malformed Authorization header: expected 'Bearer mrlab_<id>_<secret>'")
    parts = value.strip().split("_", 2)
    if len(parts) != 3:
        raise Unauthorized("malformed token")
    _, token_id, secret = parts
    with catalog.session() as s:
        row = s.get(Token, token_id)
        if row is None or row.revoked_at is not None or not hmac.compare_digest(row.secret_sha256, _hash(secret)):
            raise Unauthorized("unknown or revoked token")
        row.last_used_at = datetime.now(UTC)
        return row


def live_token(catalog: Catalog, token_id: str) -> Token:
    """The token row of `token_id` if it exists and is not revoked, else Unauthorized."""
    with catalog.session() as s:
        row = s.get(Token, token_id)
        if row is None or row.revoked_at is not None:
            raise Unauthorized("unknown or revoked token")
        return row


def require(token: Token, scope: str) -> None:
    """Forbidden unless the token holds `scope` (admin holds all)."""
    held = token.scopes.split(",")
    if scope not in held and "admin" not in held:
        raise Forbidden(f"token {token.name!r} lacks scope {scope!r} (has {token.scopes})")


def require_any(token: Token, scopes) -> None:
    """Forbidden unless the token holds one of `scopes` (admin holds all)."""
    held = set(token.scopes.split(","))
    if not held & set(scopes) and "admin" not in held:
        raise Forbidden(f"token {token.name!r} needs one of the scopes {', '.join(scopes)} (has {token.scopes})")
