"""`frames.sample_rows` (a template row broadcast, then times, sequences and values) gives
the bytes of the plain construction: each record's header fields and
`TopicSpec.encode_columns` of its fields, back to back, for every subset of fields."""

from __future__ import annotations

import itertools
import struct

import numpy as np
import pytest

from mrlab.schemas import registry
from mrlab.store.mcap import records as rec
from mrlab.store.mcap.frames import sample_rows

TOPICS = ["/slave/actuators", "/lines/pressure"]


def _plain(t, items) -> bytes:
    """Row by row with struct and encode_columns (slow, obviously right)."""
    out = bytearray()
    enc = [spec.encode_columns(cols, t.size) for _, spec, cols, _ in items]
    for i in range(t.size):
        for (cid, _, _, seq), data in zip(items, enc, strict=True):
            body = data[i].tobytes()
            out += struct.pack("<BQHIQQ", 0x05, rec.MESSAGE_HEADER - rec.RECORD_PREFIX + len(body), cid,
                               int(seq[i]), int(t[i]), int(t[i])) + body
    return bytes(out)


def _subsets(spec):
    names = [f.name for f in spec.fields]
    return [c for r in range(len(names) + 1) for c in itertools.combinations(names, r)]


@pytest.mark.parametrize("n", [0, 1, 7])
def test_rows_equal_the_plain_construction_for_every_field_subset(n):
    reg = registry()
    rng = np.random.default_rng(n)
    t = np.sort(rng.integers(0, 2**62, n)).astype(np.int64)
    a, b = (reg.spec(x) for x in TOPICS)
    for sa, sb in itertools.product(_subsets(a), _subsets(b)):
        items = [(cid, spec, {c: rng.normal(size=n) for c in cols}, rng.integers(0, 2**32, n).astype(np.uint32))
                 for cid, spec, cols in [(3, a, sa), (9, b, sb)]]
        rows, rel = sample_rows(t, items)
        width = sum(rec.MESSAGE_HEADER + spec.layout(cols).itemsize for _, spec, cols, _ in items)
        assert rows.shape == (n, width)
        assert rel == [0, rec.MESSAGE_HEADER + a.layout(items[0][2]).itemsize]
        assert rows.tobytes() == _plain(t, items)
