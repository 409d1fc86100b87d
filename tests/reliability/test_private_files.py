"""The data folder is private whatever the umask the service starts under: after an
upload, a simulation, a live session, a DICOM upload attempt and a validation, every
folder is 0700 and every file 0600 (catalog, runs, uploads, sessions, caches, keys)."""

from __future__ import annotations

import io
import os
import stat
import time
import zipfile

import pytest
from fastapi.testclient import TestClient

from mrlab.api.app import create_app
from mrlab.services import Services
from mrlab.settings import Settings
from mrlab.store.catalog.tokens import create_token
from mrlab.store.private import make_private
from tests.helpers import bench_csv


@pytest.fixture
def open_umask():
    old = os.umask(0o000)  # the most permissive caller: everything would be world-writable
    yield
    os.umask(old)


def loose(root) -> list[str]:
    """Paths under root readable or writable by group or others."""
    out = []
    for dirpath, _dirnames, filenames in os.walk(root):
        for p in [dirpath] + [os.path.join(dirpath, f) for f in filenames]:
            st = os.lstat(p)
            if not stat.S_ISLNK(st.st_mode) and stat.S_IMODE(st.st_mode) & 0o077:
                out.append(f"{oct(stat.S_IMODE(st.st_mode))} {os.path.relpath(p, root)}")
    return out


def test_everything_the_service_writes_is_private(tmp_path, open_umask):
    data = tmp_path / "data"
    data.mkdir(mode=0o777)
    (data / "old-notes.txt").write_text("written before the upgrade")
    os.chmod(data / "old-notes.txt", 0o644)
    settings = Settings(data_dir=data, auto_validate=True)
    svc = Services(settings)
    try:
        bearer, _ = create_token(svc.catalog, "admin", ["admin"])
        h = {"Authorization": f"Bearer {bearer}"}
        with TestClient(create_app(settings, svc)) as c:
            r = c.post("/api/v1/runs", headers=h, files={"file": ("bench.csv", bench_csv(400), "text/csv")},
                       data={"rig": "rig-a"})
            assert r.status_code in (200, 201), r.text
            assert c.post("/api/v1/simulations", headers=h, json={"protocol": "penetration", "seed": 1}).status_code == 201
            zbuf = io.BytesIO()
            with zipfile.ZipFile(zbuf, "w") as z:
                z.writestr("img.dcm", b"not a dicom file")
            c.post("/api/v1/runs", headers=h, files={"file": ("scan.zip", zbuf.getvalue(), "application/zip")},
                   data={"rig": "rig-a"})  # refused or not, what it left must be private
            s = c.post("/api/v1/sessions", headers=h, json={"adapter": "sim", "duration_s": 0.5, "rate_hz": 500})
            assert s.status_code == 201, s.text
            sid = s.json()["id"]
            deadline = time.monotonic() + 60
            while c.get(f"/api/v1/sessions/{sid}/run", headers=h).status_code != 200:
                assert time.monotonic() < deadline
                time.sleep(0.1)
            run_id = c.get(f"/api/v1/sessions/{sid}/run", headers=h).json()["run_id"]
            assert c.get(f"/api/v1/runs/{run_id}/viewer", headers=h).status_code == 200  # secret.key, tickets
    finally:
        svc.shutdown()
    files = [p for p in data.rglob("*") if p.is_file()]
    assert len(files) >= 5 and any(p.suffix == ".mcap" for p in files) and any("catalog" in p.name for p in files)
    assert loose(data) == []


def test_make_private_tightens_what_exists_and_leaves_links(tmp_path, open_umask):
    root = tmp_path / "d"
    (root / "a" / "b").mkdir(parents=True)
    (root / "a" / "b" / "f").write_text("x")
    (root / "a" / "b" / "f").chmod(0o666)
    target = tmp_path / "outside"
    target.write_text("y")
    target.chmod(0o644)
    (root / "link").symlink_to(target)
    assert make_private(root) == 4  # root, a, b, f
    assert loose(root) == [] and stat.S_IMODE(target.stat().st_mode) == 0o644  # never follows a link out
    assert make_private(root) == 0
