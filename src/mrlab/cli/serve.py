"""`mrlab serve`: start the service (embedded default: SQLite, ./data, simulator)."""

from __future__ import annotations

import argparse
import sys

from mrlab.settings import get_settings


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("serve", help="start the REST service")
    p.add_argument("--host", help="bind address (default 127.0.0.1, MRLAB_HOST)")
    p.add_argument("--port", type=int, help="port (default 8000, MRLAB_PORT)")
    p.set_defaults(func=run)
    o = sub.add_parser("openapi", help="write the OpenAPI document")
    o.add_argument("--out", default="-", help="file, or - for stdout")
    o.set_defaults(func=openapi)


def run(args: argparse.Namespace) -> int:
    import uvicorn

    from mrlab.api.app import create_app
    from mrlab.service import Services

    overrides = {k: v for k, v in (("host", args.host), ("port", args.port)) if v is not None}
    settings = get_settings(**overrides)
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    services = Services(settings)
    token_file = services.ensure_admin_token()
    if token_file:
        print(f"mrlab: created an admin token in {token_file.resolve()} (mode 0600); "
              f"create rig tokens with: mrlab token create --name rig-a --scope read,upload", file=sys.stderr)
    print(f"mrlab: serving on http://{settings.host}:{settings.port} (data in {settings.data_dir.resolve()}, "
          f"catalog {services.catalog.engine.dialect.name}, adapter {settings.adapter})", file=sys.stderr)
    app = create_app(settings, services)
    uvicorn.run(app, host=settings.host, port=settings.port, log_level="info")
    services.shutdown()
    return 0


def openapi(args: argparse.Namespace) -> int:
    import json

    from mrlab.api.app import create_app

    doc = json.dumps(create_app(get_settings()).openapi(), indent=2, sort_keys=True) + "\n"
    if args.out == "-":
        sys.stdout.write(doc)
    else:
        with open(args.out, "w") as fh:
            fh.write(doc)
    return 0
