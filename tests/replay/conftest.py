"""Replay fixtures; analytics of the rerun binary off for every test here."""

from __future__ import annotations

import os

import pytest

os.environ["RERUN_ANALYTICS"] = "0"

from tests.replay.replay_helpers import staircase_signals, with_events


@pytest.fixture
def staircase():
    return with_events(staircase_signals())
