"""atheris harness: DICOM: the scan ingest of a baseline upload.

    .venv/bin/python fuzz/fuzz_dicom.py -runs=100000 -artifact_prefix=/tmp/ CORPUS_DIR

Only mrlab's own errors (4xx) are expected; any other exception is a crash.
tests/test_fuzz_atheris.py runs it briefly on a seed corpus built from valid inputs.
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import _targets

if __name__ == "__main__":
    _targets.run(_targets.dicom, include=["mrlab.scan", "mrlab.ingest.scan", "pydicom"],
                 imports=["pydicom", "mrlab.scan.dicom", "mrlab.scan", "mrlab.ingest.scan"])
