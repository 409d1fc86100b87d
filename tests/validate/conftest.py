import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import pytest

from mrlab.validate import load_spec


@pytest.fixture(scope="session")
def spec():
    return load_spec("v1")


@pytest.fixture(scope="session")
def spec2():
    return load_spec("v2")
