"""The session process's other threads under SCHED_FIFO just below the loop thread (`mrlab
session run` for its own threads; every session's recorder thread sets it for itself, so a
session started from a REST request's thread, at normal priority, gets it too). The loop needs the interpreter lock every cycle; with the recorder or the
CLI's own thread under normal scheduling, a thread holding the lock can be preempted by
other processes for a whole time slice while the real-time loop waits for it (priority
inversion). Threads inherit the policy of the thread that starts them, so setting it
before the session starts covers the recorder and the viewer stream; `normal()` puts this
thread back before the post-session validation. Measured at load ~25 on the 2-core VM,
5 s sessions: p99 lateness 0.49 / 0.95 ms -> 0.08 / 0.18 ms, max 81 / 69 -> 4 / 19 ms."""

from __future__ import annotations

import os

from mrlab.session.messages import DEFAULT_REALTIME_PRIORITY

HELPER_OFFSET = 10  # the helpers' priority below the loop's: the loop preempts them, other processes do not


def helpers_fifo(loop_priority: int | None) -> str | None:
    """SCHED_FIFO for this thread (and the threads it starts) `HELPER_OFFSET` below the
    loop's priority (None: the default); what was set, or None (0 asks for normal
    scheduling; refused: not permitted, nothing changes)."""
    if loop_priority == 0:
        return None
    prio = max(1, (loop_priority or DEFAULT_REALTIME_PRIORITY) - HELPER_OFFSET)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
    except (AttributeError, OSError):
        return None
    return f"helper threads SCHED_FIFO priority {prio}"


def normal() -> None:
    """This thread back to normal scheduling (best effort)."""
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError):
        pass
