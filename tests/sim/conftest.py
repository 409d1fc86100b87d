"""Long sweeps are marked slow: they run only when asked (`-m slow`)."""

from __future__ import annotations

import pytest


def pytest_collection_modifyitems(config, items):
    if "slow" in (config.getoption("-m") or ""):
        return
    skip = pytest.mark.skip(reason="long sweep: run with -m slow")
    for item in items:
        if "slow" in item.keywords and "tests/sim/" in str(item.fspath).replace("\\", "/"):
            item.add_marker(skip)
