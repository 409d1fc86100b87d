"""Fault points for the reliability suite: `MRLAB_FAULT=<point>` makes the process
kill -9 itself when it reaches `<point>`; `MRLAB_FAULT=raise:<point>` raises OSError
there instead (a failed fsync or commit). Unset in production: one environment look-up.

Points: upload.accepted (upload file published, nothing catalogued), ingest.queued
(background job recorded), ingest.published (run file published, before the catalog
commit), ingest.commit (inside the commit transaction), ingest.committed (run committed,
post-ingest jobs queued, not run), validate.running (validation job claimed, mid-way).
The three ingest.* points are in `services.publish.publish_run`, so they hold for every
new run (upload, simulation, session), not only uploads.
"""

from __future__ import annotations

import os
import signal

POINTS = ("upload.accepted", "ingest.queued", "ingest.published", "ingest.commit", "ingest.committed",
          "validate.running")


def fault(point: str) -> None:
    """Die or raise at `point` if MRLAB_FAULT names it."""
    want = os.environ.get("MRLAB_FAULT")
    if not want:
        return
    if want == point:
        os.kill(os.getpid(), signal.SIGKILL)
    if want == f"raise:{point}":
        raise OSError(f"injected fault at {point}")
