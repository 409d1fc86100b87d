"""`Settings` reads its sources without pydantic-settings (issue 19: its import cost every
command ~0.15 CPU s): for a grid of keyword arguments, `MRLAB_*` variables (any case) and
TOML files it gives the same values, and the same errors, as a pydantic-settings model of
the very same fields and validators with the sources the old class had."""

from __future__ import annotations

import itertools
from typing import Any

import pytest
from pydantic import ValidationError
from pydantic_settings import BaseSettings, PydanticBaseSettingsSource, SettingsConfigDict

from mrlab.settings import Settings, get_settings
from mrlab.settings_env import toml_values


class _Toml(PydanticBaseSettingsSource):
    def get_field_value(self, field: Any, field_name: str) -> tuple[Any, str, bool]:
        return None, field_name, False

    def __call__(self) -> dict[str, Any]:
        return toml_values()


class Reference(Settings, BaseSettings):  # type: ignore[misc]
    """Settings' fields and validators read by pydantic-settings, as before."""

    model_config = SettingsConfigDict(env_prefix="MRLAB_", extra="ignore")

    def __init__(self, **values: Any) -> None:
        BaseSettings.__init__(self, **values)

    @classmethod
    def settings_customise_sources(cls, settings_cls, init_settings, env_settings, dotenv_settings,
                                   file_secret_settings):
        return (init_settings, env_settings, _Toml(settings_cls))


ENVS = [
    {},
    {"MRLAB_PORT": "8123", "MRLAB_AUTO_VALIDATE": "false", "MRLAB_SPEC_VERSION": "v2"},
    {"mrlab_data_dir": "{tmp}/lower", "MRLAB_INGEST_PROCESSES": "1", "MRLAB_RRD_AHEAD": "no"},
    {"MRLAB_DATABASE_URL": "", "MRLAB_STORE_URL": "file:///x", "MRLAB_CACHE_MAX_BYTES": "100000000"},
    {"MRLAB_JOB_LEASE_S": "30", "MRLAB_JOB_HEARTBEAT_S": "5", "MRLAB_UNKNOWN_THING": "1", "OTHER_PORT": "1"},
    {"MRLAB_MAX_COLUMNS": "12", "MRLAB_MAX_COMPRESSION_RATIO": "7.5", "MRLAB_SESSION_RT": "mlock,gc"},
]
TOMLS = [None, '[mrlab]\nport = 9000\nspec_version = "t1"\ningest_workers = 3\n',
         '[mrlab]\ndata_dir = "{tmp}/toml"\nauto_validate = false\nnot_a_setting = 1\n']
KWARGS = [{}, {"port": 7000}, {"data_dir": "{tmp}/kw", "auto_validate": True, "database_url": None}]
BAD = [
    {"MRLAB_PORT": "0"}, {"MRLAB_PORT": "http"}, {"MRLAB_JOB_LEASE_S": "0"}, {"MRLAB_JOB_HEARTBEAT_S": "40"},
    {"MRLAB_SESSION_RT": "fast"}, {"MRLAB_SCHEDULER_AT": "25:00"}, {"MRLAB_AUTO_VALIDATE": "maybe"},
    {"MRLAB_INGEST_WORKERS": "0", "MRLAB_MAX_LINE_BYTES": "10"}, {"MRLAB_NIGHTLY_EXECUTOR": "cloud"},
]


def _setup(monkeypatch, tmp_path, env: dict[str, str], toml: str | None) -> None:
    for key in [k for k in __import__("os").environ if k.upper().startswith("MRLAB_")]:
        monkeypatch.delenv(key)
    for k, v in env.items():
        monkeypatch.setenv(k, v.replace("{tmp}", str(tmp_path)))
    if toml is not None:
        cfg = tmp_path / "mrlab.toml"
        cfg.write_text(toml.replace("{tmp}", str(tmp_path)))
        monkeypatch.setenv("MRLAB_CONFIG_FILE", str(cfg))


def _kw(kwargs: dict[str, Any], tmp_path) -> dict[str, Any]:
    return {k: v.replace("{tmp}", str(tmp_path)) if isinstance(v, str) else v for k, v in kwargs.items()}


@pytest.mark.parametrize(("env", "toml", "kwargs"), list(itertools.product(ENVS, TOMLS, KWARGS)))
def test_the_same_values_as_pydantic_settings(monkeypatch, tmp_path, env, toml, kwargs):
    _setup(monkeypatch, tmp_path, env, toml)
    got = get_settings(**_kw(kwargs, tmp_path))
    assert type(got) is Settings
    assert got.model_dump() == Reference(**_kw(kwargs, tmp_path)).model_dump()


def test_the_environment_wins_over_the_file_and_arguments_over_both(monkeypatch, tmp_path):
    _setup(monkeypatch, tmp_path, {"MRLAB_PORT": "8001"}, "[mrlab]\nport = 9000\nhost = \"0.0.0.0\"\n")
    assert (Settings().port, Settings().host) == (8001, "0.0.0.0")
    assert Settings(port=7000).port == 7000


def _errors(exc: ValidationError) -> list[dict[str, Any]]:
    return [{**e, "ctx": repr(e.get("ctx"))} for e in exc.errors(include_url=False)]


@pytest.mark.parametrize("env", BAD)
def test_the_same_errors_as_pydantic_settings(monkeypatch, tmp_path, env):
    _setup(monkeypatch, tmp_path, env, None)
    with pytest.raises(ValidationError) as ours:
        Settings()
    with pytest.raises(ValidationError) as ref:
        Reference()
    assert _errors(ours.value) == _errors(ref.value)
    assert ours.value.title == "Settings" and str(ours.value).splitlines()[1:] == str(ref.value).splitlines()[1:]
