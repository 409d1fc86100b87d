"""`mrlab ingest FILE`'s receive and parse started before the service is up: a worker
thread copies the file into the store's temp folder (hashing it as it goes), then parses
that copy a bounded number of blocks ahead, while the main thread loads the catalog and
validation stack (~0.8 s of imports on one core otherwise idle). The converter takes the
parsed blocks (`take`) only for the very bytes it ingests (the same SHA-256, format,
limits and profile); otherwise it parses the upload as always. Errors of the parse are
re-raised where the converter meets them, so a bad file is refused exactly as before."""

from __future__ import annotations

import contextvars
import hashlib
import os
import threading
from collections import deque
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from mrlab.ingest.columns import Profile
    from mrlab.ingest.limits import Limits
    from mrlab.ingest.sources import Block, TabularSource
    from mrlab.store.files import LocalStore

AHEAD_BYTES = 64 << 20  # parsed columns held ahead of the converter at most (a 10-min 1 kHz, 13-column CSV is 62 MB)

_offered: dict[str, EarlyIngest] = {}  # sha256 -> the early parse of those bytes (this process)
_offered_lock = threading.Lock()


class EarlyIngest:
    """Copy `file` to a temp file of `store` (SHA-256 on the way), then parse the copy
    ahead in blocks (at most `ahead_bytes` of parsed columns waiting). `copied()` waits for
    the copy; `close()` stops the parse and drops what it holds."""

    def __init__(self, file: Path, store: LocalStore, limits: Limits, profile_path: Path | None,
                 ahead_bytes: int = AHEAD_BYTES) -> None:
        self.file = Path(file)
        self.filename = self.file.name
        self.tmp = store.temp_path(".part")
        self.limits = limits
        self.profile_path = profile_path
        self.profile: Profile | None = None
        self.ahead_bytes = ahead_bytes
        self.sha256: str | None = None
        self.fmt: str | None = None
        self.names: list[str] | None = None
        self.types: dict[str, str] | None = None
        self._copy_error: BaseException | None = None
        self._copied = threading.Event()
        self._cond = threading.Condition()
        self._items: deque[tuple[bool, Any]] = deque()  # (ok, Block | exception); ends with (True, None)
        self._held = 0  # bytes of the blocks waiting
        self._stop = False
        self._taken = False
        self._handed = False  # the temp copy went to the caller (`copied()`): accepting it owns it
        ctx = contextvars.copy_context()  # progress reports of the parse reach the caller's listener
        self._thread = threading.Thread(target=ctx.run, args=(self._work,), name="mrlab-early", daemon=True)

    def start(self) -> EarlyIngest:
        self._thread.start()
        return self

    def copied(self) -> tuple[Path, str]:
        """The temp copy and its SHA-256 once the copy is complete; the copy's error if it failed."""
        self._copied.wait()
        if self._copy_error is not None:
            raise self._copy_error
        assert self.sha256 is not None
        self._handed = True
        return self.tmp, self.sha256

    def close(self) -> None:
        """Stop the parse, release its blocks and its offer; the temp copy is removed
        unless `copied()` handed it over (accepting it owns it)."""
        with self._cond:
            self._stop = True
            self._items.clear()
            self._held = 0
            self._cond.notify_all()
        self._thread.join()
        with _offered_lock:
            if self.sha256 is not None and _offered.get(self.sha256) is self:
                del _offered[self.sha256]
        if not self._handed:
            self.tmp.unlink(missing_ok=True)

    # -- the worker ----------------------------------------------------------------

    def _work(self) -> None:
        try:
            self._copy()
        except BaseException as exc:  # handed to `copied()`
            self._copy_error = exc
            self.tmp.unlink(missing_ok=True)
            self._copied.set()
            return
        try:
            self._parse()
        finally:
            self._copied.set()  # also when the parse gave up before its first block

    def _copy(self) -> None:
        from mrlab.store.writeback import (
            copy_with_writeback,  # deferred: start-up time (issue 19), the CLI's ingest only
        )

        h = hashlib.sha256()

        def chunk(data: bytes) -> None:
            if self._stop:  # closed (the ingest failed before accepting): the copy is dropped
                raise InterruptedError("early copy stopped")
            h.update(data)

        fd = os.open(self.tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with open(self.file, "rb") as src, os.fdopen(fd, "wb") as dst:
            copy_with_writeback(src, dst, chunk)  # the same copy as `Ingestor.accept_path`
        self.sha256 = h.hexdigest()

    def _parse(self) -> None:
        """Parse the copy as `pipeline.write_tabular` would; any error before the first
        block leaves no offer (the converter meets it again itself)."""
        from mrlab.ingest.columns import (  # deferred: start-up time (issue 19), the CLI's ingest only
            Profile,
            map_columns,
        )
        from mrlab.ingest.sources import (  # deferred: start-up time (issue 19), the CLI's ingest only
            TABULAR,
            detect_format,
            open_source,
        )
        from mrlab.ingest.tabular import block_types  # deferred: start-up time (issue 19), the CLI's ingest only

        try:
            fmt = detect_format(self.tmp, self.filename, None)
            if fmt not in TABULAR:
                return
            profile = Profile.load(self.profile_path) if self.profile_path else None
            source = open_source(self.tmp, fmt, self.filename, self.limits)
            types = block_types(map_columns(source.names, file=self.filename, profile=profile))
            blocks = source.blocks(types)
        except Exception:
            return
        self.fmt, self.profile, self.names, self.types = fmt, profile, list(source.names), types
        with _offered_lock:
            assert self.sha256 is not None
            _offered.setdefault(self.sha256, self)
        it = iter(blocks)
        first = True
        while True:
            try:
                block = next(it)
            except StopIteration:
                self._put(True, None, 0)
                return
            except BaseException as exc:  # re-raised where the converter meets it
                self._put(False, exc, 0)
                return
            finally:
                if first:  # the copy is open for reading: the caller may move (accept) it now
                    first = False
                    self._copied.set()
            if not self._put(True, block, sum(a.nbytes for a in block.columns.values())):
                close = getattr(it, "close", None)
                if close is not None:
                    close()
                return

    def _put(self, ok: bool, item: Any, nbytes: int) -> bool:
        """Queue one item, waiting while more than `ahead_bytes` are held; False once stopped."""
        with self._cond:
            while not self._stop and self._held and self._held + nbytes > self.ahead_bytes:
                self._cond.wait()
            if self._stop:
                return False
            self._items.append((ok, item))
            self._held += nbytes
            self._cond.notify_all()
            return True

    # -- the converter's side ------------------------------------------------------

    def _blocks(self, types: dict[str, str]) -> Iterator[Block]:
        if types != self.types:
            raise RuntimeError(f"early parse of {self.filename} was of columns {self.types}, asked for {types}")
        while True:
            with self._cond:
                while not self._items and not self._stop:
                    self._cond.wait()
                if self._stop:  # closed under a converter still reading: never a silently short run
                    raise RuntimeError(f"early parse of {self.filename} closed while its blocks were read")
                ok, item = self._items.popleft()
                if ok and item is not None:
                    self._held -= sum(a.nbytes for a in item.columns.values())
                self._cond.notify_all()
            if not ok:
                raise item
            if item is None:
                return
            yield item


def take(sha256: str, fmt: str, filename: str, limits: Limits, profile: Profile | None) -> TabularSource | None:
    """The early parse of the upload with this checksum, if there is one of these bytes
    read the same way (format, file name in messages, limits, profile); once only."""
    from mrlab.ingest.sources import TabularSource  # deferred: start-up time (issue 19)

    with _offered_lock:
        e = _offered.get(sha256)
        if e is None or e._taken or (e.fmt, e.filename, e.limits, e.profile) != (fmt, filename, limits, profile):
            return None
        e._taken = True
    assert e.names is not None
    return TabularSource(list(e.names), e._blocks)
