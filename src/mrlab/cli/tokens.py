"""`mrlab token create|revoke|ls`: tokens per rig or person, with scopes."""

from __future__ import annotations

import argparse

from mrlab.settings import get_settings


def register(sub: argparse._SubParsersAction) -> None:
    t = sub.add_parser("token", help="manage bearer tokens")
    ts = t.add_subparsers(dest="token_cmd", required=True)
    c = ts.add_parser("create", help="create a token; prints it once")
    c.add_argument("--name", required=True, help="rig or person, e.g. rig-a")
    c.add_argument("--scope", required=True, help="comma-separated: read, upload, drive, admin")
    c.set_defaults(func=create)
    r = ts.add_parser("revoke", help="revoke a token by id, or all live tokens of a name")
    r.add_argument("token")
    r.set_defaults(func=revoke)
    ls = ts.add_parser("ls", help="list tokens (never their secrets)")
    ls.set_defaults(func=list_)


def _catalog():
    from mrlab.store.catalog import Catalog

    s = get_settings()
    s.data_dir.mkdir(parents=True, exist_ok=True)
    return Catalog(s.catalog_url)


def create(args: argparse.Namespace) -> int:
    from mrlab.store.catalog.tokens import create_token

    bearer, row = create_token(_catalog(), args.name, args.scope)
    print(bearer)
    return 0


def revoke(args: argparse.Namespace) -> int:
    from mrlab.store.catalog.tokens import revoke_token

    for tid in revoke_token(_catalog(), args.token):
        print(f"revoked {tid}")
    return 0


def list_(args: argparse.Namespace) -> int:
    from mrlab.store.catalog.tokens import list_tokens

    for r in list_tokens(_catalog()):
        state = "revoked" if r.revoked_at else "live"
        print(f"{r.id}  {r.name:20} {r.scopes:24} {state:8} created {r.created_at:%Y-%m-%d %H:%M}")
    return 0
