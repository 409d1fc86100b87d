"""A catalog and a data folder that do not belong together (another MRLAB_DATABASE_URL,
a restored half) refuse to start with a clear message and change nothing; a folder
stamped with one catalog's id never starts on another."""

from __future__ import annotations

import os
import socket
import subprocess
import sys

import pytest

from mrlab.errors import CatalogMismatch
from mrlab.ingest.meta import RunMeta
from mrlab.services import Services
from mrlab.settings import Settings
from tests.helpers import bench_csv
from tests.reliability.durability import contents


def _installation(root, name: str) -> Settings:
    settings = Settings(data_dir=root / name, auto_validate=False)
    svc = Services(settings)
    csv = root / f"{name}.csv"
    csv.write_bytes(bench_csv(500, seed=len(name)))
    svc.ingest_now(svc.ingestor.accept_path(csv), RunMeta(rig=name))
    svc.shutdown()
    return settings


def _tree(folder) -> dict:
    return {p.relative_to(folder).as_posix(): p.stat().st_size for p in folder.rglob("*") if p.is_file()}


def test_another_installations_catalog_refuses_and_touches_nothing(tmp_path):
    a, b = _installation(tmp_path, "a"), _installation(tmp_path, "b")
    before, files = contents(a.data_dir), _tree(a.data_dir)
    crossed = Settings(data_dir=a.data_dir, database_url=b.catalog_url, auto_validate=False)
    with pytest.raises(CatalogMismatch, match="the catalog is cat_[0-9a-f]+ but the data folder belongs to cat_"):
        Services(crossed)
    assert contents(a.data_dir) == before and _tree(a.data_dir) == files


def test_a_new_empty_catalog_refuses_a_stamped_folder(tmp_path):
    a = _installation(tmp_path, "a")
    before = _tree(a.data_dir)
    fresh = Settings(data_dir=a.data_dir, database_url=f"sqlite:///{tmp_path}/new.sqlite", auto_validate=False)
    with pytest.raises(CatalogMismatch, match="this catalog has no id"):
        Services(fresh)
    assert _tree(a.data_dir) == before


def test_a_folder_with_files_but_no_stamp_refuses_a_stamped_catalog(tmp_path):
    a = _installation(tmp_path, "a")
    (a.data_dir / "catalog-id").unlink()
    with pytest.raises(CatalogMismatch, match="has run files and no catalog-id"):
        Services(a)


def test_serve_and_fsck_refuse_with_the_message(tmp_path):
    a, b = _installation(tmp_path, "a"), _installation(tmp_path, "b")
    env = {**os.environ, "MRLAB_DATA_DIR": str(a.data_dir), "MRLAB_DATABASE_URL": b.catalog_url}
    fsck = subprocess.run([sys.executable, "-m", "mrlab.cli.main", "fsck"], env=env, capture_output=True, text=True, timeout=120)
    assert fsck.returncode == 7 and "belongs to cat_" in fsck.stderr, fsck.stderr
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    serve = subprocess.run([sys.executable, "-m", "mrlab.cli.main", "serve", "--port", str(port)], env=env,
                           capture_output=True, text=True, timeout=120)
    assert serve.returncode != 0 and "belongs to cat_" in serve.stderr, serve.stderr
