"""The third-party MCAP conformance corpus (foxglove/mcap, ../shared/data/mcap_conformance):
every file goes through `rewrite` into a run MCAP and reads back, with the `mcap`
package's reader, equal to its expected JSON; truncated copies are recovered (and the
result re-read) or rejected with a CorruptMcap reason, never another exception.

Compared semantically: ids are renumbered by the writer and record order may differ
where the spec allows it, so schemas, channels, attachments and metadata compare as
sets and messages as a multiset (plus log-time order from the indexed reader).
"""

from __future__ import annotations

import io
import json
import random
from pathlib import Path

import pytest
from mcap.reader import make_reader

from mrlab.errors import CorruptMcap
from mrlab.store.mcap.copy import rewrite
from mrlab.store.mcap.reader import read_summary
from mrlab.store.mcap.recover import check, recover
from mrlab.store.mcap.writer import RunMcapWriter

CORPUS = Path(__file__).resolve().parents[4] / "shared" / "data" / "mcap_conformance" / "data"
FILES = sorted(CORPUS.glob("*/*.mcap")) if CORPUS.is_dir() else []
pytestmark = pytest.mark.skipif(not FILES, reason="../shared/data/mcap_conformance is not present")


def _expected(path: Path) -> dict:
    doc = json.loads(path.with_suffix(".json").read_text())
    schemas, channels = {}, {}
    messages, attachments, metadata = [], [], []
    for r in doc["records"]:
        f = dict(r["fields"])
        kind = r["type"]
        if kind == "Schema":
            schemas[f["id"]] = (f["name"], f["encoding"], bytes(int(b) for b in f["data"]))
        elif kind == "Channel":
            channels[f["id"]] = f
        elif kind == "Message":
            messages.append(f)
        elif kind == "Attachment":
            attachments.append((f["name"], f["media_type"], int(f["log_time"]), int(f["create_time"]), bytes(int(b) for b in f["data"])))
        elif kind == "Metadata":
            metadata.append((f["name"], tuple(sorted(f["metadata"].items()))))
    chan = {
        cid: (c["topic"], c["message_encoding"], tuple(sorted(c["metadata"].items())), schemas.get(c["schema_id"]) if c["schema_id"] != "0" else None)
        for cid, c in channels.items()
    }
    msgs = sorted(
        (chan[m["channel_id"]][0], int(m["log_time"]), int(m["publish_time"]), int(m["sequence"]), bytes(int(b) for b in m["data"]))
        for m in messages
    )
    return {
        "schemas": {s for cid, s in schemas.items() if any(c["schema_id"] == cid for c in channels.values())},
        "channels": set(chan.values()),
        "messages": msgs,
        "attachments": sorted(attachments),
        "metadata": sorted(metadata),
    }


def _read_back(data: bytes) -> dict:
    reader = make_reader(io.BytesIO(data), validate_crcs=True)
    summary = reader.get_summary()
    assert summary is not None and summary.statistics is not None
    schemas = {(s.name, s.encoding, s.data) for s in summary.schemas.values()}
    chan = {
        c.id: (c.topic, c.message_encoding, tuple(sorted(c.metadata.items())), (lambda s: (s.name, s.encoding, s.data) if s else None)(summary.schemas.get(c.schema_id)))
        for c in summary.channels.values()
    }
    ordered = [(ch.topic, m.log_time, m.publish_time, m.sequence, m.data) for _, ch, m in reader.iter_messages(log_time_order=True)]
    assert [m[1] for m in ordered] == sorted(m[1] for m in ordered), "indexed reader did not give log-time order"
    assert summary.statistics.message_count == len(ordered)
    if ordered:
        assert summary.chunk_indexes, "messages but no chunk index"
    return {
        "schemas": schemas,
        "channels": set(chan.values()),
        "messages": sorted(ordered),
        "attachments": sorted((a.name, a.media_type, a.log_time, a.create_time, a.data) for a in reader.iter_attachments()),
        "metadata": sorted((m.name, tuple(sorted(m.metadata.items()))) for m in reader.iter_metadata()),
    }


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_rewrite_reads_back_as_expected(path: Path, tmp_path: Path) -> None:
    out = tmp_path / "run.mcap"
    with open(out, "wb") as f:
        w = RunMcapWriter(f)
        report = rewrite(path, w)
        w.finish()
    expected = _expected(path)
    got = _read_back(out.read_bytes())
    assert got == expected
    assert report.messages == len(expected["messages"])
    assert report.problems == []  # no corpus topic is a registry topic
    check(out)
    summary = read_summary(out)
    assert summary.message_count == len(expected["messages"])
    assert summary.indexed
    check(path, require_summary=False)  # the source: sound, summary or not


def _cut_points(size: int, rng: random.Random) -> list[int]:
    """Inside the header, mid-file, inside the footer, just before the end magic, + random."""
    points = {12, size // 2, size - 8 - 10, size - 1, rng.randrange(1, size)}
    return sorted(p for p in points if 0 < p < size)


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_truncated_copies_recover_or_reject(path: Path, tmp_path: Path) -> None:
    data = path.read_bytes()
    expected = _expected(path)
    rng = random.Random(path.name)
    for cut in _cut_points(len(data), rng):
        src = tmp_path / f"cut{cut}.mcap"
        src.write_bytes(data[:cut])
        with pytest.raises(CorruptMcap) as err:
            check(src)
        assert err.value.reason
        dst = tmp_path / f"rec{cut}.mcap"
        try:
            report = recover(src, dst)
        except CorruptMcap as exc:
            assert exc.reason, "rejected without a reason"
            continue
        got = _read_back(dst.read_bytes())  # the recovered file is complete and indexed
        check(dst)
        assert len(got["messages"]) == report.messages
        assert set(got["messages"]) <= set(expected["messages"])
        assert set(got["attachments"]) <= set(expected["attachments"])
        assert set(got["metadata"]) <= set(expected["metadata"])
        if report.reason is not None:
            assert 0 <= report.bytes_dropped <= cut
