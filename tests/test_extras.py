"""Optional features name the extra that installs them when their packages are missing."""

from __future__ import annotations

import sys

import pytest

from mrlab.cli import exits
from mrlab.extras import EXTRAS, MissingExtra, require


def test_require_names_the_extra():
    with pytest.raises(MissingExtra, match=r"needs the 's3' extra .*pip install 'mrlab\[s3\]'"):
        require("s3", "mrlab_no_such_module")
    assert require("dask", "json").dumps  # an installed module is returned


@pytest.mark.parametrize("extra, module, build", [
    ("s3", "boto3", lambda tmp: __import__("mrlab.store.files", fromlist=["open_store"]).open_store(
        tmp, "s3://bucket/prefix?endpoint=http://127.0.0.1:9")),
    ("postgres", "psycopg", lambda tmp: __import__("mrlab.store.catalog", fromlist=["Catalog"]).Catalog(
        "postgresql+psycopg://u@127.0.0.1:9/x")),
])  # fmt: skip
def test_a_feature_without_its_packages_says_which_extra(tmp_path, monkeypatch, extra, module, build):
    monkeypatch.setitem(sys.modules, module, None)  # import raises ImportError
    with pytest.raises(MissingExtra, match=rf"'{extra}' extra") as e:
        build(tmp_path)
    assert EXTRAS[extra].split(" (")[0] in str(e.value)
    assert exits.of_exception(e.value) == exits.ERROR


def test_the_dask_executor_without_distributed(monkeypatch):
    from mrlab.report.dask_executor import DaskValidationExecutor

    monkeypatch.setitem(sys.modules, "distributed", None)
    ex = DaskValidationExecutor.__new__(DaskValidationExecutor)
    ex._client = None
    with pytest.raises(MissingExtra, match="'dask' extra"):
        ex._connect()
