"""`mrlab ingest` runs numpy's BLAS on one thread unless the user chose (its idle OpenBLAS
worker spins ~0.1 CPU s at import otherwise); set only before numpy loads."""

from __future__ import annotations

import subprocess
import sys

CODE = """
import os, sys
from mrlab.cli.common import blas_one_thread
{before}
blas_one_thread()
print(os.environ.get("OPENBLAS_NUM_THREADS"))
"""


def _run(before: str = "", env_value: str | None = None) -> str:
    import os

    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    if env_value is not None:
        env["OPENBLAS_NUM_THREADS"] = env_value
    out = subprocess.run([sys.executable, "-c", CODE.format(before=before)], env=env, capture_output=True,
                         text=True, check=True)
    return out.stdout.strip()


def test_one_thread_when_numpy_is_not_loaded():
    assert _run() == "1"


def test_the_users_choice_is_kept():
    assert _run(env_value="4") == "4"


def test_nothing_once_numpy_is_loaded():
    assert _run(before="import numpy") == "None"


def test_the_ingest_command_asks_for_it_before_anything_loads_numpy():
    code = ("import sys, mrlab.cli.common as c\n"
            "seen = []\n"
            "import mrlab.cli.runs as r\n"
            "r.blas_one_thread = lambda: seen.append('numpy' in sys.modules)\n"
            "from mrlab.cli.main import main\n"
            "main(['ingest', '/nonexistent.csv'])\n"
            "print(seen)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.strip() == "[False]", out.stderr
