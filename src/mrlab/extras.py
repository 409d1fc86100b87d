"""Optional features and the pip extra that installs each (`mrlab[postgres]`, `[s3]`,
`[dask]`): `require()` imports a feature's module or says which extra to install."""

from __future__ import annotations

import importlib
from types import ModuleType

from mrlab.errors import MissingExtra

EXTRAS: dict[str, str] = {
    "postgres": "the PostgreSQL catalog (MRLAB_DATABASE_URL=postgresql+psycopg://...)",
    "s3": "the S3 run store (MRLAB_STORE_URL=s3://...)",
    "dask": "the Dask nightly executor (MRLAB_NIGHTLY_EXECUTOR=dask-local or dask://...)",
}


def require(extra: str, module: str) -> ModuleType:
    """`module`, imported; if it is missing, a MissingExtra naming `extra` and the command."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingExtra(f"{EXTRAS[extra]} needs the '{extra}' extra ({exc.name or module} is not installed): "
                           f"pip install 'mrlab[{extra}]'") from None
