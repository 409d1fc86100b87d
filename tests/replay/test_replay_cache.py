"""The .rrd cache: built once per run and blueprint version, rebuilt when the MCAP changes."""

from __future__ import annotations

import os

import pytest

from mrlab.errors import NotFound
from mrlab.replay import BLUEPRINT_VERSION, cached_rrd
from tests.replay.replay_helpers import rrd_rows, staircase_signals, with_events, write_run_mcap


@pytest.fixture
def run_mcap(tmp_path):
    return write_run_mcap(tmp_path / "run.mcap", with_events(staircase_signals(duration_s=2.0)))


def test_cache_builds_once_and_reuses(run_mcap, tmp_path):
    cache = tmp_path / "cache"
    first = cached_rrd("r1", run_mcap, "staircase", cache)
    assert first.name.startswith(f"r1.staircase.bp{BLUEPRINT_VERSION}.")
    mtime = first.stat().st_mtime_ns
    again = cached_rrd("r1", run_mcap, "staircase", cache)
    assert again == first and again.stat().st_mtime_ns == mtime  # not re-exported
    temporal, _ = rrd_rows(first)
    assert temporal["/position/q1"] == 2000
    assert temporal["/position/z"] == 0  # pruned by the `fields:` metadata, as ingested
    assert temporal["/verdicts/motion_transmission.dead_zone"] == 2


def test_changed_mcap_or_kind_gives_a_new_file_and_drops_the_old(run_mcap, tmp_path):
    cache = tmp_path / "cache"
    first = cached_rrd("r1", run_mcap, "staircase", cache)
    st = run_mcap.stat()
    os.utime(run_mcap, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))
    second = cached_rrd("r1", run_mcap, "staircase", cache)
    assert second != first and second.is_file() and not first.exists()
    other = cached_rrd("r1", run_mcap, "free", cache)
    assert other != second and not second.exists()
    assert sorted(p.name for p in cache.glob("*.rrd")) == [other.name]


def test_cache_refuses_bad_ids_and_missing_runs(run_mcap, tmp_path):
    with pytest.raises(ValueError, match="run_id"):
        cached_rrd("../etc", run_mcap, "staircase", tmp_path)
    with pytest.raises(ValueError, match="unknown experiment kind"):
        cached_rrd("r1", run_mcap, "nope", tmp_path)
    with pytest.raises(NotFound):
        cached_rrd("r2", tmp_path / "missing.mcap", "staircase", tmp_path)
