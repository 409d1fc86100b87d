"""`session.helpers_rt`: the session process's helper threads SCHED_FIFO below the loop
when permitted, inherited by the threads started after, and back to normal after."""

from __future__ import annotations

import os
import threading

from mrlab.session.helpers_rt import HELPER_OFFSET, helpers_fifo, normal
from mrlab.session.messages import DEFAULT_REALTIME_PRIORITY


def _in_thread(fn):
    out = {}
    t = threading.Thread(target=lambda: out.update(fn()))
    t.start()
    t.join()
    return out


def _may_fifo() -> bool:
    def probe():
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        except OSError:
            return {"ok": False}
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        return {"ok": True}

    return _in_thread(probe)["ok"]


def test_priority_zero_asks_for_nothing():
    got = _in_thread(lambda: {"text": helpers_fifo(0), "policy": os.sched_getscheduler(0)})
    assert got == {"text": None, "policy": os.SCHED_OTHER}


def test_helpers_below_the_loop_inherited_by_new_threads_then_normal_again():
    def body():
        text = helpers_fifo(None)
        seen = {}
        child = threading.Thread(target=lambda: seen.update(policy=os.sched_getscheduler(0),
                                                            prio=os.sched_getparam(0).sched_priority))
        child.start()
        child.join()
        mine = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
        normal()
        return {"text": text, "child": seen, "mine": mine, "after": os.sched_getscheduler(0)}

    got = _in_thread(body)
    assert got["after"] == os.SCHED_OTHER
    if not _may_fifo():  # not permitted: nothing changed, and it says so by returning None
        assert got["text"] is None and got["mine"][0] == os.SCHED_OTHER
        return
    prio = DEFAULT_REALTIME_PRIORITY - HELPER_OFFSET
    assert got["text"] == f"helper threads SCHED_FIFO priority {prio}"
    assert got["mine"] == (os.SCHED_FIFO, prio) and got["child"] == {"policy": os.SCHED_FIFO, "prio": prio}
    assert _in_thread(lambda: {"t": helpers_fifo(5)})["t"] == "helper threads SCHED_FIFO priority 1"  # floor 1
