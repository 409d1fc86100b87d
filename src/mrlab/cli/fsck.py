"""`mrlab fsck [--recatalogue] [--remove] [--quick] [--json]`: is the catalog consistent
with the data folder? Exit 0 consistent (after the repairs asked for), 5 inconsistencies
remain (listed), 7 the catalog is not the data folder's, else the status of the error
(`mrlab.cli.exits`)."""

from __future__ import annotations

import json

import click

from mrlab.cli import exits

EXIT_CLEAN, EXIT_INCONSISTENT, EXIT_FOREIGN = exits.OK, exits.SPEC_FAILED, exits.UNAVAILABLE


@click.command("fsck")
@click.option("--recatalogue", is_flag=True,
              help="Catalogue valid run files (unnamed or quarantined) that the catalog lacks.")
@click.option("--remove", is_flag=True,
              help="Delete files no catalog row names and quarantined files (after --recatalogue).")
@click.option("--quick", is_flag=True, help="Skip the SHA-256 of upload files.")
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
def fsck(recatalogue: bool, remove: bool, quick: bool, as_json: bool) -> int:
    """Check the catalog against the data folder (and repair on request)."""
    from mrlab.errors import CatalogMismatch  # deferred: start-up of mrlab fsck (issue 19)
    from mrlab.settings import get_settings  # deferred: start-up of mrlab fsck (issue 19)
    from mrlab.store import fsck as check  # deferred: start-up of mrlab fsck (issue 19)
    from mrlab.store.catalog import Catalog  # deferred: start-up of mrlab fsck (issue 19)
    from mrlab.store.files import open_store  # deferred: start-up of mrlab fsck (issue 19)
    from mrlab.store.identity import ensure_identity  # deferred: start-up of mrlab fsck (issue 19)

    settings = get_settings()
    store = open_store(settings.data_dir, settings.store_url)
    catalog = Catalog(settings.catalog_url)
    try:
        try:
            ensure_identity(catalog, store.data_dir)
        except CatalogMismatch as exc:
            click.echo(f"mrlab fsck: {exc.detail}", err=True)
            return EXIT_FOREIGN
        rep = check.check(catalog, store, hashes=not quick)
        if recatalogue:
            check.recatalogue(catalog, store, rep)
        if remove:
            check.remove(store, rep)
    finally:
        catalog.dispose()
    click.echo(json.dumps(rep.as_dict(), indent=2) if as_json else check.to_text(rep))
    return EXIT_CLEAN if rep.clean else EXIT_INCONSISTENT
