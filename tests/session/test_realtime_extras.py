"""`session.realtime`: what a real-time loop takes besides SCHED_FIFO (a core of its own,
locked memory, the cyclic collector off), reported in its `realtime` event and undone when
the loop ends; a session started from a thread at normal scheduling (a REST request's)
still gets its recorder thread SCHED_FIFO below the loop and off the loop's core."""

from __future__ import annotations

import gc
import os
import threading

import pytest

from mrlab.session.helpers_rt import HELPER_OFFSET
from mrlab.session.loop import Session
from mrlab.session.manager import SessionManager
from mrlab.session.messages import DEFAULT_REALTIME_PRIORITY, SessionRequest
from mrlab.session.realtime import RtOptions, loop_cpu
from tests.session.test_realtime_default import fifo_permitted


def test_options_parse_any_subset_or_none_and_refuse_others():
    assert RtOptions.parse("affinity,mlock,gc") == RtOptions()
    assert RtOptions.parse(" gc ") == RtOptions(affinity=False, mlock=False, gc=True)
    assert RtOptions.parse("none") == RtOptions.parse("") == RtOptions(False, False, False)
    assert RtOptions.parse("mlock,affinity").text() == "affinity,mlock"
    with pytest.raises(ValueError, match="unknown isolcpus"):
        RtOptions.parse("gc,isolcpus")


def _locked_kb() -> int:
    with open("/proc/self/status") as fh:
        return next(int(line.split()[1]) for line in fh if line.startswith("VmLck:"))


def _run(manager: SessionManager, monkeypatch, prio=None) -> tuple[list[str], dict]:
    """A 0.3 s session started from a thread at normal scheduling (as a request thread is),
    with what its recorder thread and its loop had while it ran."""
    seen: dict = {}
    helper = Session._helper_thread

    def spy(self) -> None:
        helper(self)
        seen["recorder"] = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority, os.sched_getaffinity(0))

    realtime_hook = Session._realtime

    def loop_spy(self) -> None:
        realtime_hook(self)
        seen["loop"] = (os.sched_getaffinity(0), gc.isenabled(), _locked_kb())

    monkeypatch.setattr(Session, "_helper_thread", spy)
    monkeypatch.setattr(Session, "_realtime", loop_spy)
    out: dict = {}

    def start() -> None:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        out["info"] = manager.start(SessionRequest(adapter="sim", duration_s=0.3, realtime_priority=prio))

    t = threading.Thread(target=start)
    t.start()
    t.join()
    sid = out["info"].id
    manager.wait(sid, 30)
    assert manager.join(sid, 30)
    texts = [e.text for e in manager._get(sid).events if e.kind.startswith("realtime")]
    return texts, seen


def test_a_session_takes_a_core_locked_memory_and_no_gc_then_gives_them_back(tmp_path, monkeypatch):
    m = SessionManager(tmp_path / "runs", heartbeat_timeout_s=None)
    try:
        texts, seen = _run(m, monkeypatch)
    finally:
        m.shutdown()
    assert len(texts) == 1
    cpu = loop_cpu()
    if cpu is not None:
        assert f"; CPU {cpu} (affinity)" in texts[0]
        assert seen["loop"][0] == {cpu}
        assert cpu not in seen["recorder"][2]  # the helpers keep off the loop's core
    assert "; cyclic GC off during the loop" in texts[0] and seen["loop"][1] is False
    assert gc.isenabled()  # on again after the loop
    if "memory locked (mlockall)" in texts[0]:
        assert seen["loop"][2] > 0
        assert _locked_kb() == 0  # unlocked at the loop's end
    else:
        assert "memory not locked (" in texts[0]
    if fifo_permitted():  # the recorder, started from a normal thread, is SCHED_FIFO below the loop
        assert seen["recorder"][:2] == (os.SCHED_FIFO, DEFAULT_REALTIME_PRIORITY - HELPER_OFFSET)


def test_none_and_priority_zero_take_nothing(tmp_path, monkeypatch):
    m = SessionManager(tmp_path / "runs", heartbeat_timeout_s=None, rt=RtOptions.parse("none"))
    try:
        texts, seen = _run(m, monkeypatch)
        assert len(texts) == 1 and ";" not in texts[0]
        assert seen["loop"][1] is True and seen["loop"][2] == 0
        texts0, seen0 = _run(m, monkeypatch, prio=0)
        assert texts0 == [] and seen0["recorder"][0] == os.SCHED_OTHER
    finally:
        m.shutdown()
