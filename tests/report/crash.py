"""A worker entry point that dies like a segfaulting or OOM-killed worker: handed to the
process pool as its `task` (functools.partial is picklable, and 'spawn' workers import
this module through the caller's sys.path)."""

from __future__ import annotations

import os

from mrlab.report.executor import _validate_chunk


def die_on(doomed: str, config, run_ids, spec_version, digest=None):
    """Validate `run_ids` as usual, but end the worker process abruptly (no cleanup, no
    result: what the pool sees of a SIGKILL or a segfault) when it reaches `doomed`."""
    out = []
    for rid in run_ids:
        if rid == doomed:
            os._exit(137)
        out.extend(_validate_chunk(config, [rid], spec_version, digest))
    return out


def always_die(config, run_ids, spec_version, digest=None):
    os._exit(3)
