"""`mrlab.readahead.prefetch`: items in order, the producer's error re-raised at its place,
at most `depth` items read ahead, and the worker stopped when the consumer stops early."""

from __future__ import annotations

import threading

import pytest

from mrlab.readahead import prefetch


def test_items_in_order_and_all_of_them():
    assert list(prefetch(iter(range(1000)), depth=3)) == list(range(1000))
    assert list(prefetch(iter([]))) == []


def test_error_comes_after_the_items_before_it():
    def items():
        yield 1
        yield 2
        raise ValueError("bad block 3")

    got = []
    with pytest.raises(ValueError, match="bad block 3"):
        for x in prefetch(items(), depth=1):
            got.append(x)
    assert got == [1, 2]


def test_reads_at_most_depth_ahead_and_stops_with_the_consumer():
    produced = []
    gate = threading.Event()

    def items():
        for i in range(100):
            produced.append(i)
            yield i

    it = prefetch(items(), depth=2, name="mrlab-test-read")
    assert next(it) == 0
    gate.wait(0.3)  # let the worker run ahead as far as the queue allows
    # one taken, two queued, one more held by the producer waiting for room: at most 4
    assert len(produced) <= 4
    it.close()  # the consumer stops: the worker is joined, nothing more is read
    n = len(produced)
    gate.wait(0.2)
    assert len(produced) == n
    assert not any(t.name == "mrlab-test-read" for t in threading.enumerate())
