"""Two independent MCAP readers for the tests: the `mcap` Python reader (CRCs checked,
every protobuf message decoded with the file's own schema) and the TypeScript reader
(`@mcap/core` under node, tests/node/read_mcap.mjs, protobufjs decoding as Foxglove does).
Both return the same shape: per topic the message count, schema name and the fields
present (set in at least one message), plus the chunk time ranges."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

NODE_DIR = Path(__file__).resolve().parent / "node"


def python_read(path: Path) -> dict:
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    out: dict = {"channels": {}, "chunks": []}
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        out["chunks"] = [(ci.message_start_time, ci.message_end_time) for ci in summary.chunk_indexes]
        out["metadata"] = sorted(m.name for m in summary.metadata_indexes)
        for schema, channel, _message, decoded in reader.iter_decoded_messages(log_time_order=True):
            c = out["channels"].setdefault(channel.topic, {"schema": schema.name, "count": 0, "fields": set()})
            c["count"] += 1
            c["fields"].update(fd.name for fd, _ in decoded.ListFields())
        f.seek(0)
        for _ in make_reader(f, validate_crcs=True).iter_messages(log_time_order=False):
            pass  # a second full pass without the heap: every chunk's CRC once more
    return out


def node_read(path: Path) -> dict:
    """The TypeScript reader's summary; skips (saying why) where node or the npm package
    is missing (`make node` installs it)."""
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed: the TypeScript MCAP reader check needs node (apt-get install nodejs)")
    if not (NODE_DIR / "node_modules" / "@mcap" / "core").is_dir():
        pytest.skip("tests/node/node_modules is missing: run `make node` (npm ci in tests/node) for the @mcap/core check")
    proc = subprocess.run([node, str(NODE_DIR / "read_mcap.mjs"), str(path)], capture_output=True, text=True, timeout=120)
    if proc.returncode != 0:
        raise AssertionError(f"@mcap/core could not read {path.name}: {proc.stderr.strip()[-2000:]}")
    raw = json.loads(proc.stdout)
    out = {"channels": {}, "chunks": [(int(a), int(b)) for a, b in raw["chunks"]], "metadata": sorted(raw["metadata"]),
           "first": {}, "time_ordered": all(c["time_ordered"] for c in raw["channels"])}
    for c in raw["channels"]:
        got = out["channels"].setdefault(c["topic"], {"schema": c["schema"], "count": 0, "fields": set()})
        got["count"] += c["count"]
        got["fields"].update(c["fields"])
        out["first"].setdefault(c["topic"], c["first"])
    return out


def both_readers(path: Path) -> dict:
    """Read `path` with both readers, assert they agree on topics, schemas, counts, fields
    present and chunks, and that no two chunks overlap in time; the Python result (with
    the node reader's first decoded message per topic under `first`, if node ran)."""
    py = python_read(path)
    assert_no_overlapping_chunks(py["chunks"])
    try:
        js = node_read(path)
    except pytest.skip.Exception:
        return py
    assert js["chunks"] == py["chunks"]
    assert js["time_ordered"], "@mcap/core: messages not in log-time order"
    for topic, c in py["channels"].items():
        j = js["channels"].get(topic)
        assert j is not None, f"{topic}: not seen by @mcap/core"
        assert (j["schema"], j["count"]) == (c["schema"], c["count"]), topic
        if c["schema"] and c["count"]:
            # protobufjs (defaults on) reports proto3 defaults of non-optional fields too
            assert c["fields"] <= j["fields"], topic
    assert set(js["channels"]) == set(py["channels"])
    py["first"] = js["first"]
    return py


def assert_no_overlapping_chunks(chunks: list[tuple[int, int]]) -> None:
    spans = sorted(chunks)
    for (a0, a1), (b0, b1) in zip(spans, spans[1:]):
        # messages of one instant may straddle a chunk boundary: touching is not overlapping
        assert b0 >= a1, f"chunk time ranges overlap: [{a0}, {a1}] and [{b0}, {b1}]"
