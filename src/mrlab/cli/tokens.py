"""`mrlab token create|revoke|ls`: tokens per rig or person, with scopes."""

from __future__ import annotations

import click

from mrlab.cli.common import emit, json_option


def _catalog():
    from mrlab.settings import get_settings  # deferred: start-up of mrlab tokens (issue 19)
    from mrlab.store.catalog import Catalog  # deferred: start-up of mrlab tokens (issue 19)

    s = get_settings()
    s.data_dir.mkdir(parents=True, exist_ok=True)
    return Catalog(s.catalog_url)


def _row(r) -> dict:
    return {"id": r.id, "name": r.name, "scopes": r.scopes.split(",") if isinstance(r.scopes, str) else r.scopes,
            "created_at": r.created_at.isoformat(), "revoked_at": r.revoked_at.isoformat() if r.revoked_at else None}


@click.group("token")
def token() -> None:
    """Manage bearer tokens (per rig or person, with scopes)."""


@token.command("create")
@click.option("--name", required=True, help="Rig or person, e.g. rig-a.")
@click.option("--scope", required=True, help="Comma-separated: read, upload, drive, admin.")
@json_option
def create(name: str, scope: str, as_json: bool) -> int:
    """Create a token; prints the bearer secret once (it is stored hashed)."""
    from mrlab.store.catalog.tokens import create_token  # deferred: start-up of mrlab tokens (issue 19)

    bearer, row = create_token(_catalog(), name, scope)
    emit({"token": bearer, **_row(row)}, as_json, lambda: [bearer])
    return 0


@token.command("revoke")
@click.argument("token")
@json_option
def revoke(token: str, as_json: bool) -> int:
    """Revoke TOKEN (a token id), or every live token of the name TOKEN."""
    from mrlab.store.catalog.tokens import revoke_token  # deferred: start-up of mrlab tokens (issue 19)

    ids = list(revoke_token(_catalog(), token))
    emit({"revoked": ids}, as_json, lambda: [f"revoked {tid}" for tid in ids])
    return 0


@token.command("ls")
@json_option
def list_(as_json: bool) -> int:
    """List tokens (never their secrets)."""
    from mrlab.store.catalog.tokens import list_tokens  # deferred: start-up of mrlab tokens (issue 19)

    rows = list(list_tokens(_catalog()))

    def text():
        for r in rows:
            state = "revoked" if r.revoked_at else "live"
            yield f"{r.id}  {r.name:20} {r.scopes:24} {state:8} created {r.created_at:%Y-%m-%d %H:%M}"

    emit([_row(r) for r in rows], as_json, text)
    return 0
