"""N hosts starting at once on an empty PostgreSQL catalog: every one migrates (under the
advisory lock) without an error, and the schema ends at the single head."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

N_HOSTS = 4

SCRIPT = """
import sys, time
from mrlab.store.catalog.db import Catalog
go = float(sys.argv[2])
while time.time() < go:
    time.sleep(0.001)
Catalog(sys.argv[1]).dispose()
print("migrated")
"""


@pytest.fixture
def empty_pg(postgres_admin_url):
    if postgres_admin_url is None:
        pytest.skip("no PostgreSQL server binaries here (apt-get install postgresql)")
    from tests.pg import fresh_database

    return fresh_database(postgres_admin_url)


def test_n_hosts_migrate_an_empty_database_at_once(empty_pg):
    from alembic.config import Config
    from alembic.script import ScriptDirectory
    from sqlalchemy import create_engine, text

    from mrlab.store.catalog.db import MIGRATIONS

    go = time.time() + 3.0  # every process imported and connected well before
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    procs = [subprocess.Popen([sys.executable, "-c", SCRIPT, empty_pg, str(go)], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=env) for _ in range(N_HOSTS)]
    outs = [p.communicate(timeout=120) for p in procs]
    failed = [(p.returncode, err[-1500:]) for p, (_, err) in zip(procs, outs) if p.returncode != 0]
    assert not failed, failed
    assert all(out.strip() == "migrated" for out, _ in outs)
    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    head = ScriptDirectory.from_config(cfg).get_current_head()
    eng = create_engine(empty_pg)
    with eng.connect() as c:
        assert [r[0] for r in c.execute(text("SELECT version_num FROM alembic_version"))] == [head]
    eng.dispose()
