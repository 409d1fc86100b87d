"""A real scan run (hazen's GE phantom pair, ingested and validated) in the MR dashboard:
the verdicts sit on the scan's own timeline (not 1.5e9 s out), the results document
stands beside the image, the ROIs are the analysis's own with their means and SDs, and
the single SNR summary is drawn as a point."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from mrlab.replay.export import export_run_file
from mrlab.store.runfile import verdicts_sidecar
from tests.replay.replay_helpers import rrd_column, rrd_rows
from tests.replay.test_replay_blueprints import blueprint_parts

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "mr_snr"


@pytest.fixture
def scan_run(tmp_path):
    if not (SHARED / "GE").is_dir():
        pytest.skip("../shared/data/mr_snr/GE is not present (hazen's phantom pair)")
    from mrlab.ingest.meta import RunMeta
    from mrlab.services import Services
    from mrlab.settings import Settings
    from mrlab.store.catalog.runs import get_run

    folder = tmp_path / "GE"
    shutil.copytree(SHARED / "GE", folder)
    svc = Services(Settings(data_dir=tmp_path / "data", auto_validate=False))
    try:
        from mrlab.ingest.bundle import bundle_folder

        b = bundle_folder(folder, svc.store.temp_path(".zip.part"))
        up = svc.ingestor.accept(b.path, filename=b.filename, content_type="application/zip", sha256=b.sha256)
        rid = svc.ingest_now(up, RunMeta(rig="scanner-1", configuration="baseline")).run_id
        svc.validator.validate(rid)
        with svc.catalog.session() as s:
            run = get_run(s, rid)
            mcap, duration_s = svc.store.local(run.mcap_path), (run.end_ns - run.start_ns) / 1e9
        yield mcap, duration_s
    finally:
        svc.shutdown()


def test_scan_run_dashboard(scan_run, tmp_path):
    mcap, duration_s = scan_run
    side = Path(verdicts_sidecar(mcap))
    assert side.is_file()
    out = export_run_file(mcap, tmp_path / "scan.rrd", kind="mr_scan", recording_id="scan", verdicts_path=side)
    temporal, static = rrd_rows(out)

    t, texts = rrd_column(out, "/log/verdicts", "TextLog:text")
    assert len(texts) >= 8  # one line per M1 field (and the checks that need a baseline)
    assert np.all((t >= 0) & (t <= duration_s + 1e-6)), t  # on the scan's timeline (0 .. 300 s)

    assert static["/scanner/results"] == 1
    [doc] = [x for _, x in [rrd_column_static(out, "/scanner/results", "TextDocument:text")]]
    assert "GE MEDICAL SYSTEMS SIGNA Explorer 1.5 T" in doc and "| subtraction | stored |" in doc
    assert "smoothed" in doc and "**Geometry**" in doc

    _, labels = rrd_column(out, "/scanner/rois", "Boxes2D:labels")
    assert all(len(x) == 5 and all("mean" in lab and "SD" in lab for lab in x) for x in labels)  # both images measured

    assert static["/scanner/snr"] == 1  # SeriesPoints styling: one summary is a visible point
    _, snr = rrd_column(out, "/scanner/snr", "Scalars:scalars")
    assert len(snr) == 1 and all(v > 0 for v in snr[0])

    classes, queries = blueprint_parts(out)
    assert classes["TextDocument"] >= 2 and "/scanner/results" in queries
    entities = set(temporal) | set(static)
    for q in ("/scanner/image", "/scanner/rois", "/scanner/results"):
        assert q in entities


def rrd_column_static(path: Path, entity: str, component: str) -> tuple[None, str]:
    """The one static value of a component (a document's text)."""
    from rerun.chunk import RrdReader

    for ch in RrdReader(str(path)).stream():
        if ch.entity_path == entity and ch.is_static:
            rb = ch.to_record_batch()
            if component in rb.schema.names:
                v = rb.column(component).to_pylist()[0]
                return None, v[0] if isinstance(v, list) else v
    raise AssertionError(f"no static {component} on {entity}")
