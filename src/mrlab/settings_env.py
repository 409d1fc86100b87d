"""Raw setting values as `mrlab.settings.Settings` reads them (an `MRLAB_*` variable,
case-insensitive, then the `[mrlab]` table of the TOML file named by MRLAB_CONFIG_FILE),
without pydantic: what the CLI's light read paths need to find the catalog."""

from __future__ import annotations

import os
import tomllib
from collections.abc import Iterable
from pathlib import Path
from typing import Any

PREFIX = "MRLAB_"
CONFIG_FILE_ENV = "MRLAB_CONFIG_FILE"


def toml_values() -> dict[str, Any]:
    """The `[mrlab]` table of the config file, {} without one (Settings' TOML source)."""
    path = os.environ.get(CONFIG_FILE_ENV)
    if not path:
        return {}
    return tomllib.loads(Path(path).read_text()).get("mrlab", {})


def env_values(names: Iterable[str]) -> dict[str, str]:
    """The settings of `names` given as `MRLAB_<name>` variables, the name matched
    case-insensitively (of two spellings, the later in the environment wins), the value
    the variable's text (the model validates it)."""
    env = {key.lower(): value for key, value in os.environ.items()}
    return {name: env[want] for name in names if (want := (PREFIX + name).lower()) in env}


def raw(name: str) -> Any:
    """The value of setting `name` (e.g. 'data_dir') before defaults: env first, then TOML."""
    value = env_values([name]).get(name)
    return value if value is not None else toml_values().get(name)


def data_dir() -> Path:
    value = raw("data_dir")
    return Path("data") if value is None else Path(value)


def default_catalog_url(data_dir_: Path) -> str:
    """The catalog without MRLAB_DATABASE_URL: the SQLite file in the data folder."""
    return f"sqlite:///{(Path(data_dir_) / 'catalog.sqlite').resolve()}"


def catalog_url() -> str:
    """`Settings().catalog_url`: MRLAB_DATABASE_URL, else the SQLite file in the data folder."""
    return raw("database_url") or default_catalog_url(data_dir())
