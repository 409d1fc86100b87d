"""The loop asks for SCHED_FIFO by default when the process may (DEFAULT_REALTIME_PRIORITY),
at the priority named when one is, and not at all with 0; refused by default is an info
event, not a warning."""

from __future__ import annotations

import os
import threading

from mrlab.session.messages import DEFAULT_REALTIME_PRIORITY, SessionRequest


def fifo_permitted() -> bool:
    """Whether a thread of this process may switch itself to SCHED_FIFO (then back)."""
    ok: list[bool] = []

    def probe() -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
            ok.append(True)
        except (AttributeError, OSError):
            ok.append(False)

    th = threading.Thread(target=probe)
    th.start()
    th.join()
    return ok[0]


def realtime_events(manager, prio):
    info = manager.start(SessionRequest(adapter="sim", duration_s=0.2, realtime_priority=prio))
    manager.wait(info.id, 30)
    return [(e.kind, e.severity, e.text) for e in manager._get(info.id).events if e.kind.startswith("realtime")]


def test_default_is_fifo_when_permitted_and_zero_is_normal(manager):
    default = realtime_events(manager, None)
    if fifo_permitted():
        assert [(k, s) for k, s, _ in default] == [("realtime", "info")]
        assert default[0][2].startswith(f"loop thread SCHED_FIFO priority {DEFAULT_REALTIME_PRIORITY} (default)")
    else:
        assert [(k, s) for k, s, _ in default] == [("realtime_unavailable", "info")]
    assert realtime_events(manager, 0) == []
    named = realtime_events(manager, 7)
    assert [(k, s) for k, s, _ in named] == ([("realtime", "info")] if fifo_permitted() else [("realtime", "warning")])
