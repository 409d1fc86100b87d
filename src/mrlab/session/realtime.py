"""What the control loop asks of the OS and the interpreter besides SCHED_FIFO (set in
`session/loop.py`): memory locked (`mlockall`, so no page of the process is paged out or
faulted in from disk mid-cycle), the loop thread on one core of its own (CPU affinity; the
session's other threads on the remaining cores) and the cyclic garbage collector off while
the loop runs (a collection holds the interpreter lock for its whole pass). Each is taken
when the process may and reported in words; each is undone when the loop ends.
`MRLAB_SESSION_RT` (Settings.session_rt) chooses which: `affinity,mlock,gc` (default) or
`none`."""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import gc
import os
from dataclasses import dataclass

MCL_CURRENT, MCL_FUTURE, MCL_ONFAULT = 1, 2, 4  # <sys/mman.h> (Linux)
LOCKED = "memory locked (mlockall)"
OPTIONS = ("affinity", "mlock", "gc")


@dataclass(frozen=True)
class RtOptions:
    """Which of the extras a session's loop takes (when the process may)."""

    affinity: bool = True
    mlock: bool = True
    gc: bool = True

    @classmethod
    def parse(cls, text: str) -> RtOptions:
        """'affinity,mlock,gc' (any subset, comma-separated) or 'none' / ''."""
        words = {w.strip() for w in text.lower().split(",") if w.strip()} - {"none"}
        unknown = words - set(OPTIONS)
        if unknown:
            raise ValueError(f"session_rt: unknown {', '.join(sorted(unknown))}; choose from {', '.join(OPTIONS)} or none")
        return cls(**{o: o in words for o in OPTIONS})

    def text(self) -> str:
        return ",".join(o for o in OPTIONS if getattr(self, o)) or "none"


def _libc():
    return ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)


def lock_memory() -> str:
    """mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT): every page the process has touched
    and touches stays in RAM (ONFAULT: mappings not yet touched, such as the 8 MB stack of
    every thread, are not filled in ahead, so the lock costs only the memory in use: without
    it a process with the service's stack loaded went from 123 MB to 1.54 GB resident, 1.9 s
    in the call). What was done, or why not (needs CAP_IPC_LOCK or RLIMIT_MEMLOCK above the
    process's size)."""
    try:
        libc = _libc()
        if libc.mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT) == 0:
            return LOCKED
        err = ctypes.get_errno()
    except (OSError, AttributeError) as exc:  # no libc mlockall (not Linux)
        return f"memory not locked ({exc})"
    return f"memory not locked (mlockall: {os.strerror(err)})"


def unlock_memory() -> None:
    try:
        _libc().munlockall()
    except (OSError, AttributeError):
        pass


def affinity() -> set[int]:
    """The cores this thread may run on (empty: unknown on this platform)."""
    try:
        return set(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return set()


def set_affinity(cpus: set[int]) -> None:
    """This thread on `cpus` (best effort)."""
    try:
        os.sched_setaffinity(0, cpus)
    except (AttributeError, OSError):
        pass


@functools.cache
def loop_cpu() -> int | None:
    """The core the loop takes: the last this process may run on (None: one core only, or
    no affinity on this platform); decided once, before any thread was kept off it."""
    try:
        cpus = sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return None
    return cpus[-1] if len(cpus) > 1 else None


def pin_loop(cpu: int | None) -> str:
    """This thread (the loop) on `cpu` alone; what was done, or why not."""
    if cpu is None:
        return "no core of its own (one core)"
    try:
        os.sched_setaffinity(0, {cpu})
    except (AttributeError, OSError) as exc:
        return f"no core of its own ({exc})"
    return f"CPU {cpu} (affinity)"


def keep_off(cpu: int | None) -> None:
    """This thread (a helper: the recorder, the CLI's main thread) on every allowed core but
    the loop's, so it never waits behind the loop for a core while holding the interpreter
    lock the loop needs next (best effort)."""
    if cpu is None:
        return
    try:
        others = set(os.sched_getaffinity(0)) - {cpu}
        if others:
            os.sched_setaffinity(0, others)
    except (AttributeError, OSError):
        pass


class GcPause:
    """The cyclic collector off for the loop's life (reference counting still frees what it
    can; cycles wait for the collection after the loop), on again at `resume`."""

    def __init__(self) -> None:
        self.was_enabled = False

    def pause(self) -> str:
        self.was_enabled = gc.isenabled()
        gc.disable()
        return "cyclic GC off during the loop"

    def resume(self) -> None:
        if self.was_enabled:
            gc.enable()


DEFAULT_RT = RtOptions()  # all three, when the process may
