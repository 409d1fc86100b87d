"""atheris harness: CSV (and any tabular format detect_format picks for a .csv name).

    .venv/bin/python fuzz/fuzz_csv.py -runs=100000 -artifact_prefix=/tmp/ CORPUS_DIR

Only mrlab's own errors (4xx) are expected; any other exception is a crash.
tests/test_fuzz_atheris.py runs it briefly on a seed corpus built from valid inputs.
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import _targets

if __name__ == "__main__":
    _targets.run(_targets.tabular, include=["mrlab.ingest"],
                 imports=["mrlab.ingest.sources", "mrlab.ingest.columns", "mrlab.ingest.tabular"])
