"""check() names what is wrong with a file; recover() drops corrupt chunks, keeps every
intact record (up to a framing break) and writes a complete, indexed file the `mcap`
reader accepts."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from mrlab.errors import CorruptMcap, NotFound
from mrlab.store.mcap.reader import McapFile, read_summary, read_topic
from mrlab.store.mcap.recover import check, recover
from mrlab.store.mcap.writer import RunMcapWriter
from tests.store.mcap.mcap_samples import T0_NS, ramp_frames

MS = 1_000_000


def _all_messages(path: Path) -> list:
    with open(path, "rb") as f:
        return list(make_reader(f, validate_crcs=True).iter_messages())


def test_a_sound_file_passes(write_run) -> None:
    check(write_run(ramp_frames(2000), chunk_size=1 << 13))


def test_bad_magic(tmp_path: Path) -> None:
    p = tmp_path / "x.mcap"
    p.write_bytes(b"PK\x03\x04 not an mcap at all")
    with pytest.raises(CorruptMcap, match="bad magic"):
        check(p)
    with pytest.raises(CorruptMcap, match="nothing to recover.*bad magic"):
        recover(p, tmp_path / "out.mcap")
    assert not (tmp_path / "out.mcap").exists()


def test_truncation_names_the_byte(write_run, tmp_path: Path) -> None:
    src = write_run(ramp_frames(2000), chunk_size=1 << 13)
    data = src.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(CorruptMcap, match=r"truncated \w+ record at byte \d+") as err:
        check(cut)
    assert err.value.fields["file"] == "cut.mcap"


def test_crc_mismatch_in_a_chunk_is_found_and_recovery_drops_only_that_chunk(write_run, tmp_path: Path) -> None:
    src = write_run(ramp_frames(4000), chunk_size=1 << 13, compression="")
    chunks = read_summary(src).chunk_indexes
    bad = chunks[3]
    data = bytearray(src.read_bytes())
    data[bad.chunk_start_offset + bad.chunk_length - 5] ^= 0xFF  # a payload byte of chunk 3
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(bytes(data))
    with pytest.raises(CorruptMcap, match=f"chunk CRC mismatch at byte {bad.chunk_start_offset}"):
        check(broken)
    out = tmp_path / "fixed.mcap"
    report = recover(broken, out)
    with McapFile(src) as mf:
        per_chunk = [sum(len(mf.message_index(ci, cid)) for cid in ci.message_index_offsets) for ci in chunks]
    assert report.messages == sum(per_chunk) - per_chunk[3] == len(_all_messages(out))  # every intact chunk kept
    assert report.chunks_dropped == 1 and report.messages_dropped == per_chunk[3]
    assert "CRC mismatch" in report.reason
    assert report.bytes_dropped == bad.chunk_length
    assert report.last_log_time_ns == chunks[-1].message_end_time
    check(out)


def test_a_killed_live_session_is_recovered_up_to_its_last_flush(tmp_path: Path) -> None:
    live = tmp_path / "live.mcap"
    f = open(live, "wb")
    w = RunMcapWriter(f)
    w.add_metadata("run", {"rig": "bench-a"})
    frames = ramp_frames(3000)
    w.write_frames({k: v for k, v in frames.items()})
    w.flush(fsync=True)
    # the process dies here: copy the bytes on disk, as a crash would leave them
    w.write_frames(ramp_frames(10, t0_ns=T0_NS + 10**10))  # never flushed
    snapshot = tmp_path / "snapshot.mcap"
    shutil.copyfile(live, snapshot)
    with pytest.raises(CorruptMcap):
        check(snapshot)
    out = tmp_path / "recovered.mcap"
    report = recover(snapshot, out)
    assert report.messages == 6000 and report.channels == 2
    assert report.last_log_time_ns == T0_NS + 2999 * MS
    assert report.bytes_dropped == 0 and report.reason.startswith("truncated: file ends")
    check(out)
    back = read_topic(out, "/slave/actuators")
    np.testing.assert_array_equal(back.columns["q1_m"], np.arange(3000.0))
    assert read_summary(out).metadata == [("run", {"rig": "bench-a"})]
    f.close()


def test_recovering_a_whole_file_keeps_everything(write_run, tmp_path: Path) -> None:
    src = write_run(ramp_frames(500))
    report = recover(src, tmp_path / "copy.mcap")
    assert (report.messages, report.reason, report.bytes_dropped) == (1000, None, 0)
    assert len(_all_messages(tmp_path / "copy.mcap")) == 1000


def test_summary_crc_mismatch(write_run, tmp_path: Path) -> None:
    src = write_run(ramp_frames(500))
    data = bytearray(src.read_bytes())
    data[-8 - 29 - 10] ^= 0x01  # inside the summary offsets
    p = tmp_path / "x.mcap"
    p.write_bytes(bytes(data))
    with pytest.raises(CorruptMcap, match="summary CRC mismatch"):
        read_summary(p)
    report = recover(p, tmp_path / "y.mcap")  # data section intact: all messages kept
    assert report.messages == 1000


def test_a_file_without_summary_is_sound_only_if_summaries_are_optional(tmp_path: Path) -> None:
    import zlib

    from mrlab.store.mcap import records as rec

    body = rec.MAGIC + rec.header("", "rig")
    body += rec.data_end(zlib.crc32(body))
    footer = rec.footer_prefix(0, 0)
    p = tmp_path / "stream.mcap"
    p.write_bytes(body + footer + b"\0\0\0\0" + rec.MAGIC)
    with pytest.raises(CorruptMcap, match="no summary"):
        check(p)
    check(p, require_summary=False)
    bad = tmp_path / "bad_crc.mcap"
    data = bytearray(p.read_bytes())
    data[len(rec.MAGIC) + 9 + 8] ^= 0x01  # "rig" -> "sig" in the header: DataEnd CRC no longer holds
    bad.write_bytes(bytes(data))
    with pytest.raises(CorruptMcap, match="data section CRC mismatch"):
        check(bad, require_summary=False)


@pytest.fixture(scope="module")
def small_run(tmp_path_factory) -> bytes:
    from mrlab.signals import TopicFrame

    t = T0_NS + np.arange(1500, dtype=np.int64) * MS
    path = tmp_path_factory.mktemp("fuzz") / "run.mcap"
    with open(path, "wb") as f:
        w = RunMcapWriter(f, chunk_size=4096)
        w.write_frames({"/slave/actuators": TopicFrame(t, {"q1_m": np.arange(1500.0)}), "/lines/pressure": TopicFrame(t[::3], {"line1_pa": np.ones(500)})})
        w.add_metadata("run", {"rig": "a"})
        w.add_attachment("upload.csv", "text/csv", b"t_s\n" * 50)
        w.finish()
    return path.read_bytes()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(flips=st.lists(st.tuples(st.floats(0, 1, exclude_max=True), st.integers(0, 255)), min_size=1, max_size=4))
def test_garbled_bytes_give_corrupt_mcap_or_a_result_never_another_error(small_run: bytes, tmp_path: Path, flips) -> None:
    """Random byte damage anywhere: every entry point either works or raises CorruptMcap
    (or, when the damage renamed the topic or its encoding, says so: NotFound, ValueError)."""
    import io

    from mrlab.store.mcap.copy import rewrite

    data = bytearray(small_run)
    for where, value in flips:
        data[int(where * len(data))] = value
    p = tmp_path / f"garbled{abs(hash(tuple(flips)))}.mcap"
    p.write_bytes(bytes(data))
    for call in (
        lambda: check(p),
        lambda: recover(p, tmp_path / "out.mcap"),
        lambda: read_summary(p),
        lambda: read_topic(p, "/slave/actuators"),
        lambda: rewrite(p, RunMcapWriter(io.BytesIO())),
    ):
        try:
            call()
        except (CorruptMcap, NotFound) as exc:
            assert exc.detail
        except ValueError as exc:
            assert "not protobuf" in str(exc), exc
