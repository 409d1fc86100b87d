import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import pytest  # noqa: E402

from mrlab.validate import load_spec  # noqa: E402


@pytest.fixture(scope="session")
def spec():
    return load_spec("v1")


def verdicts_of(result, group: str) -> dict:
    """{verdict name: Verdict} of one check group in a ValidationResult."""
    return {v.check_id.split(".", 1)[1]: v for v in result.verdicts if v.check_id.split(".", 1)[0] == group}
