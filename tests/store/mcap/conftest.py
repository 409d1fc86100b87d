"""Fixtures for the MCAP layer: a writer helper."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from mrlab.signals import TopicFrame
from mrlab.store.mcap.writer import RunMcapWriter


@pytest.fixture
def write_run(tmp_path: Path) -> Callable[..., Path]:
    """write_run(frames, name=..., **writer_kwargs) -> path of a finished run MCAP."""

    def _write(frames: dict[str, TopicFrame], name: str = "run.mcap", **kw) -> Path:
        path = tmp_path / name
        with open(path, "wb") as f:
            w = RunMcapWriter(f, **kw)
            w.write_frames(frames)
            w.finish()
        return path

    return _write
