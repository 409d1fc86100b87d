"""Start the disk's write-back of a file while it is still being written, so the fsync of
its publish waits for the last few MB instead of the whole file (on a 10-min ingest the
72 MB upload copy and the 40 MB run file cost ~0.35 s of fsync wall time otherwise).
Linux `sync_file_range(SYNC_FILE_RANGE_WRITE)`: a hint that queues the pages written so
far, no durability promise (the publish still fsyncs); elsewhere, or if the call fails,
nothing happens."""

from __future__ import annotations

import ctypes
import sys
from collections.abc import Callable
from typing import IO, Any

WRITEBACK_EVERY_BYTES = 8 << 20  # queue the write-back of each 8 MB written
SYNC_FILE_RANGE_WRITE = 2  # linux/fs.h


def _load() -> Any:
    if not sys.platform.startswith("linux"):
        return None
    try:
        # the C library already loaded into the process (dlopen of the program itself):
        # `ctypes.util.find_library` would run `ldconfig -p` in a subprocess to name it
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.sync_file_range
    except (OSError, AttributeError, TypeError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_int64, ctypes.c_int64, ctypes.c_uint]
    fn.restype = ctypes.c_int
    return fn


_sync_file_range = _load()


def start_writeback(fd: int, offset: int, nbytes: int) -> bool:
    """Queue the write-back of bytes [offset, offset + nbytes) of `fd` without waiting;
    whether the hint was given."""
    if _sync_file_range is None or nbytes <= 0:
        return False
    return _sync_file_range(fd, offset, nbytes, SYNC_FILE_RANGE_WRITE) == 0


class WritebackFile:
    """A binary file written front to back whose write-back starts every `every_bytes`
    (write, flush and fileno pass through; what it writes is unchanged)."""

    def __init__(self, fh: IO[bytes], every_bytes: int = WRITEBACK_EVERY_BYTES) -> None:
        self._fh = fh
        self._every = every_bytes
        self._base = fh.tell()  # file offset of the first byte written through this object
        self._written = 0  # bytes written through this object
        self._queued = 0  # of which those whose write-back has been queued

    def write(self, data: Any) -> int:
        n = self._fh.write(data)
        self._written += n
        if self._written - self._queued >= self._every:
            self._fh.flush()
            start_writeback(self._fh.fileno(), self._base + self._queued, self._written - self._queued)
            self._queued = self._written
        return n

    def flush(self) -> None:
        self._fh.flush()

    def fileno(self) -> int:
        return self._fh.fileno()

    @property
    def written(self) -> int:
        return self._written


def copy_with_writeback(src: IO[bytes], dst: IO[bytes], on_chunk: Callable[[bytes], Any] | None = None,
                        chunk: int = 1 << 20) -> int:
    """Copy `src` to `dst` in `chunk`s (each passed to `on_chunk`, e.g. a hash's update),
    queueing the write-back as it goes; the bytes copied."""
    out = WritebackFile(dst)
    while data := src.read(chunk):
        if on_chunk is not None:
            on_chunk(data)
        out.write(data)
    return out.written


