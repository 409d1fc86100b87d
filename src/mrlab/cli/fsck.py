"""`mrlab fsck [--recatalogue] [--remove] [--quick] [--json]`: is the catalog consistent
with the data folder? Exit 0 consistent (after the repairs asked for), 1 inconsistencies
remain (listed), 2 could not check (error), 3 the catalog is not the data folder's."""

from __future__ import annotations

import argparse
import json
import sys

from mrlab.settings import get_settings

EXIT_CLEAN, EXIT_INCONSISTENT, EXIT_ERROR, EXIT_FOREIGN = 0, 1, 2, 3


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("fsck", help="check the catalog against the data folder (and repair on request)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--recatalogue", action="store_true",
                   help="catalogue valid run files (unnamed or quarantined) that the catalog lacks")
    p.add_argument("--remove", action="store_true",
                   help="delete files no catalog row names and quarantined files (after --recatalogue)")
    p.add_argument("--quick", action="store_true", help="skip the SHA-256 of upload files")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from mrlab.store import fsck
    from mrlab.store.catalog import Catalog
    from mrlab.store.files import open_store
    from mrlab.store.identity import CatalogMismatch, ensure_identity

    settings = get_settings()
    store = open_store(settings.data_dir, settings.store_url)
    catalog = Catalog(settings.catalog_url)
    try:
        try:
            ensure_identity(catalog, store.data_dir)
        except CatalogMismatch as exc:
            print(f"mrlab fsck: {exc.detail}", file=sys.stderr)
            return EXIT_FOREIGN
        rep = fsck.check(catalog, store, hashes=not args.quick)
        if args.recatalogue:
            fsck.recatalogue(catalog, store, rep)
        if args.remove:
            fsck.remove(store, rep)
    finally:
        catalog.dispose()
    print(json.dumps(rep.as_dict(), indent=2) if args.json else fsck.to_text(rep))
    return EXIT_CLEAN if rep.clean else EXIT_INCONSISTENT
