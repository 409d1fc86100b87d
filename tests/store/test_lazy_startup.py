"""Start-up stays light: the catalog skips alembic when already at the migration heads,
and `mrlab --help` and a cached verdict's modules do not import scipy (benchmarks/
bench_startup.py times them; this checks what is imported, not how long it takes)."""

from __future__ import annotations

import subprocess
import sys

from sqlalchemy import text

from mrlab.store.catalog.db import Catalog, at_head, head_revisions


def test_heads_match_alembic():
    from alembic.config import Config
    from alembic.script import ScriptDirectory

    from mrlab.store.catalog.db import MIGRATIONS

    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    assert head_revisions() == set(ScriptDirectory.from_config(cfg).get_heads())


def test_at_head_only_when_the_version_names_the_heads(tmp_path):
    cat = Catalog(f"sqlite:///{tmp_path}/c.sqlite")
    assert at_head(cat.engine)
    with cat.engine.begin() as conn:
        conn.execute(text("UPDATE alembic_version SET version_num = '0001'"))
    assert not at_head(cat.engine)
    cat.dispose()
    fresh = Catalog(f"sqlite:///{tmp_path}/empty.sqlite", run_migrations=False)
    assert not at_head(fresh.engine)  # no alembic_version table


def test_help_and_cached_validation_modules_import_no_scipy():
    code = (
        "import contextlib, io, sys\n"
        "from mrlab.cli.main import main\n"
        "with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):\n"
        "    main(['--help'])\n"
        "import mrlab.services, mrlab.validate, mrlab.accuracy, mrlab.store.mcap\n"
        "from mrlab.validate import load_spec\n"
        "load_spec(None)\n"
        "heavy = sorted(m for m in sys.modules if m.split('.')[0] in ('scipy', 'pandas', 'rerun'))\n"
        "print(','.join(heavy))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
