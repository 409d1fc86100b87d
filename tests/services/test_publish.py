"""The one publish path (`services.publish.publish_run`): uploads, simulations and
sessions become runs through it; the writer's summary is kept (a new run is not parsed
again); a row that fails removes the file, a committed run's file is never removed."""

from __future__ import annotations

import numpy as np
import pytest

from mrlab import topic_names
from mrlab.ingest.meta import RunMeta
from mrlab.services import Services
from mrlab.services.publish import new_run_id, publish_run
from mrlab.settings import Settings
from mrlab.signals import TopicFrame
from mrlab.store.catalog.tables import Job, Run
from mrlab.store.mcap import mcapfile
from mrlab.store.mcap.reader import read_summary
from mrlab.store.mcap.writer import RunMcapWriter
from mrlab.store.runfile import event_bytes
from tests.helpers import bench_csv
from tests.reliability.durability import catalog_matches_files


@pytest.fixture
def svc(tmp_path):
    s = Services(Settings(data_dir=tmp_path / "data", auto_validate=True))
    yield s
    s.shutdown()


def _session_file(path, n=500):
    """A finished recording as a session leaves it (two topics, an event, metadata)."""
    t = 1_700_000_000_000_000_000 + np.arange(n, dtype=np.int64) * 1_000_000
    frames = {topic_names.SLAVE_ACTUATORS: TopicFrame(t, {"q1_m": np.linspace(0, 0.01, n)}),
              topic_names.MASTER_HUMAN_ACTUATORS: TopicFrame(t[::2], {"q1_m": np.linspace(0, 0.01, n)[::2]})}
    with open(path, "wb") as fh:
        w = RunMcapWriter(fh, chunk_size=1 << 12)
        ev = {"t_ns": int(t[10]), "kind": "mode", "message": "manual"}
        w.queue_message(w.register_topic(topic_names.EVENTS), int(t[10]), event_bytes(topic_names.EVENTS, ev))
        w.write_frames(frames)
        w.add_metadata("mrlab.run", {"rig": "sim", "kind": "staircase"})
        w.add_attachment("note.txt", "text/plain", b"hello", log_time_ns=int(t[0]))
        w.finish()
    return w


def test_the_writers_summary_is_what_the_file_says(tmp_path):
    w = _session_file(tmp_path / "s.mcap")
    mine, read = w.summary(), read_summary(tmp_path / "s.mcap")
    assert mine.channels == read.channels and len(mine.channels) == 3
    assert mine.metadata == read.metadata and mine.attachments == read.attachments
    assert mine.schemas == read.schemas and mine.statistics == read.statistics
    assert mine.chunk_indexes == read.chunk_indexes and len(mine.chunk_indexes) > 1
    assert (mine.profile, mine.library) == (read.profile, read.library)


def test_a_new_upload_is_catalogued_and_validated_without_parsing_its_summary(svc, tmp_path, monkeypatch):
    parsed = []
    real = mcapfile.McapFile._read_summary
    monkeypatch.setattr(mcapfile.McapFile, "_read_summary", lambda self: parsed.append(self.path) or real(self))
    csv = tmp_path / "r.csv"
    csv.write_bytes(bench_csv(1500))
    res = svc.ingest_now(svc.ingestor.accept_path(csv), RunMeta(rig="bench-a"))
    assert res.created and res.warnings == []
    with svc.catalog.session() as s:
        assert s.get(Run, res.run_id).verdict is not None
    assert [p for p in parsed if not p.name.endswith(".verdicts.mcap")] == []  # kept from the write
    assert catalog_matches_files(svc) == []  # the kept summary is the file's


@pytest.mark.parametrize("source", ["upload", "simulation", "session"])
def test_every_source_takes_the_one_path_and_leaves_nothing_when_its_row_fails(source, svc, tmp_path, monkeypatch):
    """A commit that fails (injected inside the transaction) leaves no row and no job;
    the upload's and the simulation's files go, a session's recording is kept."""
    data = tmp_path / "data"
    csv = tmp_path / "r.csv"
    csv.write_bytes(bench_csv(800))
    up = svc.ingestor.accept_path(csv) if source == "upload" else None
    rec = _session_file(tmp_path / "rec.mcap") and tmp_path / "rec.mcap"
    monkeypatch.setenv("MRLAB_FAULT", "raise:ingest.commit")
    with pytest.raises(OSError, match="injected fault at ingest.commit"):
        if source == "upload":
            svc.ingest_now(up, RunMeta(rig="bench-a"))
        elif source == "simulation":
            svc.simulate("penetration", seed=1)
        else:
            svc.catalogue_session("sess_1", rec, {"rig": "sim", "kind": "staircase"})
    with svc.catalog.session() as s:
        assert s.query(Run).count() == 0 and s.query(Job).count() == 0
    assert len(list((data / "runs").glob("*.mcap"))) == (1 if source == "session" else 0)
    assert list((data / "tmp").iterdir()) == []
    monkeypatch.delenv("MRLAB_FAULT")
    if source == "session":  # the kept file is an orphan the next start quarantines
        assert len(svc._orphans()) == 1


def test_a_failure_after_the_commit_keeps_the_committed_run(svc, tmp_path, monkeypatch):
    """`ingest.committed` raises after the transaction: the run is in the catalog, so its
    file must stay (removing it would leave a row naming a missing file)."""
    monkeypatch.setenv("MRLAB_FAULT", "raise:ingest.committed")
    w = _session_file(tmp_path / "rec.mcap")
    run_id = new_run_id()
    with pytest.raises(OSError):
        publish_run(svc.catalog, svc.store, run_id, tmp_path / "rec.mcap", meta={"rig": "sim"}, source="session",
                    written=w)
    monkeypatch.delenv("MRLAB_FAULT")
    with svc.catalog.session() as s:
        assert s.get(Run, run_id) is not None
    assert svc.store.run_path(run_id).is_file() and catalog_matches_files(svc) == []


def test_the_callers_rows_and_jobs_commit_with_the_run(svc, tmp_path):
    _session_file(tmp_path / "rec.mcap")
    run_id = new_run_id()

    def rows(s, run):
        run.session_id = "sess_9"

    pub = publish_run(svc.catalog, svc.store, run_id, tmp_path / "rec.mcap", meta={"rig": "sim"}, source="session",
                      post_ingest=["validate"], rows=rows)
    assert pub.run_id == run_id and pub.path == svc.store.run_path(run_id) and len(pub.jobs) == 1
    assert pub.summary.message_count == 751  # read from the file: no writer was handed over
    with svc.catalog.session() as s:
        assert s.get(Run, run_id).session_id == "sess_9"
        assert s.get(Job, pub.jobs[0].id).status == "queued"
    assert not (tmp_path / "rec.mcap").exists()  # moved, not copied
