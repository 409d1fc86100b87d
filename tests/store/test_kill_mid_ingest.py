"""kill -9 in the middle of an ingest, then restart: the catalog is consistent, partial
files are gone and the uncatalogued upload is quarantined (kept, not deleted) with a
record of why, and the same file ingests cleanly."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np

from mrlab.services import Services
from mrlab.settings import Settings


def test_kill_9_mid_ingest_then_restart(tmp_path):
    import pyarrow as pa
    import pyarrow.csv as pc

    n = 1_000_000  # long enough to catch the process mid-way
    t = np.arange(n) / 1000.0
    pc.write_csv(pa.table({"t_s": t, "slave_q1_mm": np.sin(t), "line1_psi": np.cos(t)}), tmp_path / "big.csv")
    data = tmp_path / "data"
    env = {**os.environ, "MRLAB_DATA_DIR": str(data), "MRLAB_AUTO_VALIDATE": "false"}
    proc = subprocess.Popen([sys.executable, "-m", "mrlab.cli.main", "ingest", str(tmp_path / "big.csv"), "--rig", "r"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:  # wait until the MCAP is being written
        parts = list((data / "tmp").glob("*.mcap.part")) if (data / "tmp").exists() else []
        if parts and parts[0].stat().st_size > 1_000_000:
            break
        time.sleep(0.02)
    else:
        proc.kill()
        raise AssertionError(f"ingest never reached the MCAP write: {proc.communicate()}")
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()

    svc = Services(Settings(data_dir=data, auto_validate=False))
    report = svc.startup()
    assert report.cleaned, report
    assert any(k.startswith("uploads/") for k in report.orphans), report
    assert list((data / "tmp").iterdir()) == []
    assert list((data / "runs").glob("*.mcap")) == []
    with svc.catalog.session() as s:
        from sqlalchemy import func, select

        from mrlab.store.catalog.tables import Run, Upload

        assert s.scalar(select(func.count()).select_from(Run)) == 0
        assert s.scalar(select(func.count()).select_from(Upload)) == 0
    events = [json.loads(x)["event"] for x in (data / "recovery.log").read_text().splitlines()]
    assert events == ["cleaned_partial_files", "quarantined_files"]
    assert [k.split("/", 2)[2] for k in report.quarantined] == report.orphans
    assert all((data / k).is_file() for k in report.quarantined)

    from mrlab.ingest.meta import RunMeta

    res = svc.ingest_now(svc.ingestor.accept_path(tmp_path / "big.csv"), RunMeta(rig="r"))
    assert res.created
    svc.shutdown()
