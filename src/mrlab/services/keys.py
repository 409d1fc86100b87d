"""The service's signing key (viewer tickets, browser session cookies): configured, or
generated once and kept in the data folder so every process of one service shares it."""

from __future__ import annotations

import os
import secrets
from pathlib import Path


def load_key(secret_key: str | None, data_dir: Path) -> bytes:
    """The configured key, else a random one kept (mode 0600) in `data_dir/secret.key`."""
    if secret_key:
        return secret_key.encode()
    path = Path(data_dir) / "secret.key"
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".secret.key.{os.getpid()}")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w") as fh:
            fh.write(secrets.token_urlsafe(32))
        try:
            os.link(tmp, path)  # first writer wins; others read its key
        except FileExistsError:
            pass
        finally:
            tmp.unlink()
    return path.read_text().strip().encode()
