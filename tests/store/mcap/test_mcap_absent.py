"""Fields a log never recorded are absent from the run file's messages (proto3
`optional`), not written as 0.0: checked with the mcap Python reader and @mcap/core, and
our own readers (topics, windows, load_run) treat absent as absent."""

from __future__ import annotations

import numpy as np
import pytest

from mrlab.ingest.meta import RunMeta
from mrlab.services.ingest import Ingestor
from mrlab.store.catalog import Catalog
from mrlab.store.files import LocalStore
from mrlab.store.mcap.reader import read_topic
from mrlab.store.runfile import load_run
from mrlab.store.topics import read_window
from tests.mcap_readers import both_readers

T0 = 1_700_000_000_000_000_000


@pytest.fixture
def ingested(tmp_path):
    """A CSV with slave q1 (zeros: recorded zeros stay present), slave q2, line 1 only,
    and no z anywhere."""
    n = 2000
    t = np.arange(n) / 1000.0
    rows = ["t_s,slave_q1_mm,slave_q2_mm,line1_psi"] + [f"{a:.3f},0,{np.sin(a):.9g},{2 + a:.6g}" for a in t]
    path = tmp_path / "noz.csv"
    path.write_text("\n".join(rows) + "\n")
    store = LocalStore(tmp_path / "data")
    cat = Catalog(f"sqlite:///{tmp_path}/data/catalog.sqlite")
    ing = Ingestor(cat, store)
    res = ing.ingest(ing.accept_path(path), RunMeta(rig="r", clock_epoch_ns=T0))
    yield store.run_path(res.run_id), n
    cat.dispose()


def test_absent_fields_are_not_in_the_messages(ingested) -> None:
    path, n = ingested
    got = both_readers(path)
    slave = got["channels"]["/slave/actuators"]
    assert slave["count"] == n and slave["fields"] == {"q1_m", "q2_m"}  # no z_m: never recorded
    assert got["channels"]["/lines/pressure"]["fields"] == {"line1_pa"}
    if "first" in got:  # the TypeScript reader, as Foxglove decodes (defaults on): no z_m either
        assert set(got["first"]["/slave/actuators"]) == {"q1_m", "q2_m"}
        assert got["first"]["/slave/actuators"]["q1_m"] == 0  # a recorded 0 is present
        assert set(got["first"]["/lines/pressure"]) == {"line1_pa"}


def test_our_readers_treat_absent_as_absent(ingested) -> None:
    path, n = ingested
    fr = read_topic(path, "/slave/actuators")
    assert set(fr.columns) == {"q1_m", "q2_m"}
    np.testing.assert_array_equal(fr.columns["q1_m"], np.zeros(n))
    run = load_run(path)
    assert run.has("slave_q1") and run.has("slave_q2") and not run.has("slave_z")
    assert not run.has("line2") and run.has("line1")
    w = read_window(path, "/slave/actuators", run_start_ns=T0, start_s=0.5, end_s=1.0, max_points=100)
    assert set(w.columns) == {"q1_m", "q2_m"} and w.total == 500
    empty = read_window(path, "/slave/actuators", run_start_ns=T0, start_s=100.0, end_s=101.0)
    assert empty.count == 0 and set(empty.columns) == {"q1_m", "q2_m"}  # the run's fields, none of the others


def test_nan_is_a_value_not_absence(tmp_path) -> None:
    """A recorded NaN (an uploaded MCAP may hold one) is present with the value NaN; a
    field never given is absent; frames of one topic with different fields both decode."""
    from mrlab.signals import TopicFrame
    from mrlab.store.mcap.writer import RunMcapWriter

    t = T0 + np.arange(10, dtype=np.int64) * 1_000_000
    force = np.arange(10.0)
    force[3] = np.nan
    path = tmp_path / "nan.mcap"
    with open(path, "wb") as f:
        w = RunMcapWriter(f)
        w.write_frames({"/needle/load": TopicFrame(t, {"force_n": force})})
        w.write_frames({"/needle/load": TopicFrame(t + 10_000_000, {"force_n": force, "deflection_m": np.ones(10)})})
        w.finish()
    got = both_readers(path)
    assert got["channels"]["/needle/load"]["fields"] == {"force_n", "deflection_m"}
    fr = read_topic(path, "/needle/load")
    assert np.isnan(fr.columns["force_n"][3]) and np.isnan(fr.columns["force_n"][13])
    # deflection was given for the second half only: NaN where a message left it out
    assert np.isnan(fr.columns["deflection_m"][:10]).all() and (fr.columns["deflection_m"][10:] == 1).all()
    first = read_topic(path, "/needle/load", end_ns=int(t[-1]) + 1)
    assert set(first.columns) == {"force_n"}  # the window holds no deflection at all
