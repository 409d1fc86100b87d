"""MCAP ingest with recover=true keeps every intact chunk around a corrupt one (one
flipped bit in a 25,000-message file drops one chunk, counted in the warnings and the
run's metadata); valid files without a summary section (24 of the 416 conformance
files) ingest as valid, not 'recovered'."""

from __future__ import annotations

from pathlib import Path

import pytest

from mrlab.errors import CorruptMcap
from mrlab.ingest.meta import RunMeta
from mrlab.services import Services
from mrlab.settings import Settings
from mrlab.store.catalog.runs import run_metadata
from mrlab.store.catalog.tables import Run
from mrlab.store.mcap.reader import McapFile, read_summary
from mrlab.store.mcap.recover import check
from mrlab.store.mcap.writer import RunMcapWriter
from tests.store.mcap.mcap_samples import ramp_frames

CORPUS = Path(__file__).resolve().parents[3] / "shared" / "data" / "mcap_conformance" / "data"


@pytest.fixture
def svc(tmp_path):
    s = Services(Settings(data_dir=tmp_path / "data", auto_validate=False))
    yield s
    s.shutdown()


def test_one_flipped_bit_drops_one_chunk_and_keeps_the_rest(svc, tmp_path):
    src = tmp_path / "rig.mcap"
    with open(src, "wb") as f:
        w = RunMcapWriter(f, chunk_size=1 << 16)
        w.write_frames(ramp_frames(12_500))  # 2 topics: 25,000 messages
        w.finish()
    chunks = read_summary(src).chunk_indexes
    assert len(chunks) >= 5
    bad = chunks[len(chunks) // 2]
    with McapFile(src) as mf:
        in_bad = sum(len(mf.message_index(bad, cid)) for cid in bad.message_index_offsets)
    data = bytearray(src.read_bytes())
    data[bad.chunk_start_offset + bad.chunk_length // 2] ^= 0x10  # one bit, mid-chunk
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(bytes(data))

    with pytest.raises(CorruptMcap, match="add recover=true"):
        svc.ingest_now(svc.ingestor.accept_path(broken), RunMeta(rig="bench-a"))
    res = svc.ingest_now(svc.ingestor.accept_path(broken), RunMeta(rig="bench-a"), recover=True)
    assert res.created
    assert any(f"dropped 1 corrupt chunk(s) holding {in_bad} messages" in w for w in res.warnings), res.warnings
    with svc.catalog.session() as s:
        run = s.get(Run, res.run_id)
        meta = run_metadata(run)
        assert run.recovered and run.message_count == 25_000 - in_bad
    assert meta["recovery_chunks_dropped"] == "1" and meta["recovery_messages_dropped"] == str(in_bad)
    check(svc.store.local(run.mcap_path))


SUMMARYLESS = sorted(CORPUS.glob("*/*.mcap")) if CORPUS.is_dir() else []


@pytest.mark.skipif(not SUMMARYLESS, reason="../shared/data/mcap_conformance is not present")
def test_valid_files_without_a_summary_ingest_as_valid(svc):
    without = []
    for p in SUMMARYLESS:
        try:
            check(p)
        except CorruptMcap:
            check(p, require_summary=False)  # whole, just no summary
            without.append(p)
    assert len(without) == 24 and "OneMessage.mcap" in {p.name for p in without}
    for p in without:
        res = svc.ingest_now(svc.ingestor.accept_path(p), RunMeta(rig="conformance"))
        assert res.warnings == [], (p.name, res.warnings)
        with svc.catalog.session() as s:
            run = s.get(Run, res.run_id)
            assert not run.recovered and "recovered" not in run_metadata(run), p.name
