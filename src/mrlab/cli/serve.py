"""`mrlab serve`: start the service (embedded default: SQLite, ./data, simulator);
`mrlab openapi`: write the OpenAPI document."""

from __future__ import annotations

import json
import sys

import click

from mrlab.cli.common import emit, json_option, note


@click.command("serve")
@click.option("--host", help="Bind address (default 127.0.0.1, MRLAB_HOST).")
@click.option("--port", type=click.IntRange(1, 65535), help="Port (default 8000, MRLAB_PORT).")
@json_option
def serve(host: str | None, port: int | None, as_json: bool) -> int:
    """Start the REST service; with --json the start-up facts are one JSON line on stdout."""
    import uvicorn  # deferred: start-up time (issue 19), loads uvicorn only when used

    from mrlab.api.app import create_app  # deferred: start-up of mrlab serve (issue 19)
    from mrlab.services import Services  # deferred: start-up of mrlab serve (issue 19)
    from mrlab.settings import get_settings  # deferred: start-up of mrlab serve (issue 19)

    overrides = {k: v for k, v in (("host", host), ("port", port)) if v is not None}
    settings = get_settings(**overrides)
    if settings.ingest_processes is None:  # the service: uploads ingested in worker processes
        settings = settings.model_copy(update={"ingest_processes": True})
    if settings.rrd_ahead is None:  # the service: a new upload's .rrd exported ahead of its first viewer
        settings = settings.model_copy(update={"rrd_ahead": True})
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    services = Services(settings)
    if services.rrd_ahead is not None:
        services.rrd_ahead.warm()  # its worker loads the export's stack while the service starts
    token_file = services.ensure_admin_token()
    if token_file:
        note(f"mrlab: created an admin token in {token_file.resolve()} (mode 0600); "
             f"create rig tokens with: mrlab token create --name rig-a --scope read,upload")
    url = f"http://{settings.host}:{settings.port}"
    if as_json:
        click.echo(json.dumps({"url": url, "data_dir": str(settings.data_dir.resolve()),
                               "catalog": services.catalog.engine.dialect.name, "adapter": settings.adapter,
                               "admin_token_file": str(token_file.resolve()) if token_file else None}))
        sys.stdout.flush()
    note(f"mrlab: serving on {url} (data in {settings.data_dir.resolve()}, "
         f"catalog {services.catalog.engine.dialect.name}, adapter {settings.adapter})")
    app = create_app(settings, services)
    uvicorn.run(app, host=settings.host, port=settings.port, log_level="info")
    services.shutdown()
    return 0


@click.command("openapi")
@click.option("--out", default="-", show_default=True, help="File to write, or - for stdout.")
@json_option
def openapi(out: str, as_json: bool) -> int:
    """Write the OpenAPI document (`make openapi` keeps api/openapi.json fresh)."""
    from mrlab.api.app import create_app  # deferred: start-up of mrlab serve (issue 19)
    from mrlab.settings import get_settings  # deferred: start-up of mrlab serve (issue 19)

    schema = create_app(get_settings()).openapi()
    doc = json.dumps(schema, indent=2, sort_keys=True) + "\n"
    if out == "-":
        sys.stdout.write(doc)
        return 0
    with open(out, "w") as fh:
        fh.write(doc)
    ops = sum(len(v) for v in schema.get("paths", {}).values())
    emit({"out": out, "paths": len(schema.get("paths", {})), "operations": ops}, as_json,
         lambda: [f"wrote {out} ({ops} operations)"])
    return 0
