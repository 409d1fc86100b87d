"""Write-back hints leave a file's bytes unchanged and cover what was written, in order,
once per `every_bytes`; without the system call they do nothing."""

from __future__ import annotations

import hashlib
import io

from mrlab.store import writeback


def test_hints_cover_the_written_ranges_and_the_bytes_are_unchanged(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(writeback, "start_writeback", lambda fd, off, n: calls.append((off, n)) or True)
    data = bytes(range(256)) * 4096  # 1 MiB
    path = tmp_path / "f.bin"
    with open(path, "wb") as fh:
        fh.write(b"head")  # the wrapper starts at the file's offset, not 0
        w = writeback.WritebackFile(fh, every_bytes=100_000)
        for i in range(0, len(data), 30_000):
            w.write(data[i : i + 30_000])
        w.flush()
        assert w.written == len(data)
    assert path.read_bytes() == b"head" + data
    assert calls[0][0] == 4
    for (a, n), (b, _) in zip(calls, calls[1:]):
        assert a + n == b  # contiguous, no gap, no overlap
        assert n >= 100_000
    assert calls[-1][0] + calls[-1][1] <= 4 + len(data)
    assert len(data) - (calls[-1][0] + calls[-1][1] - 4) < 100_000  # what is left is the tail


def test_the_real_call_and_its_absence_both_keep_the_bytes(tmp_path, monkeypatch):
    data = b"x" * (3 * writeback.WRITEBACK_EVERY_BYTES // 2)
    for fn in (writeback._sync_file_range, None):
        monkeypatch.setattr(writeback, "_sync_file_range", fn)
        path = tmp_path / f"c{fn is None}.bin"
        seen = hashlib.sha256()
        with open(path, "wb") as dst:
            n = writeback.copy_with_writeback(io.BytesIO(data), dst, seen.update)
        assert n == len(data)
        assert path.read_bytes() == data
        assert seen.hexdigest() == hashlib.sha256(data).hexdigest()
    assert not writeback.start_writeback(0, 0, 0)  # nothing to queue
