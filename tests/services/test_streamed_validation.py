"""The automatic validation of a tabular ingest judges the blocks the ingest parsed
(`validate.stream`), not a read of the file it just wrote; a re-validation reads the
stored run block by block; both reach the verdicts of the run read whole."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from mrlab.ingest.meta import RunMeta
from mrlab.services import Services, validator
from mrlab.settings import Settings


@pytest.fixture
def svc(tmp_path):
    s = Services(Settings(data_dir=tmp_path / "data", auto_validate=True))
    yield s
    s.shutdown()


def _csv(path, n: int = 6000, clip: bool = False) -> None:
    rng = np.random.default_rng(1)
    t = np.arange(n) / 1000
    s = np.sin(2 * np.pi * 0.5 * t)
    q1 = 10 * s + rng.normal(0, 0.01, n)
    cols = {"t_s": t, "slave_q1_mm": np.minimum(q1, 8.0) if clip else q1, "slave_q2_mm": 5 * s,
            "master_q1_mm": 10 * s, "line1_psi": 30 + s + rng.normal(0, 0.01, n),
            "imu_theta_deg": 2 * s + rng.normal(0, 0.01, n), "imu_phi_deg": s}
    df = pd.DataFrame(cols)
    df.to_csv(path, index=False)


def _plain(v: dict) -> dict:
    return {k: (str(x) if isinstance(x, float) else x) for k, x in v.items() if k not in ("id", "created_at")}


@pytest.mark.parametrize("clip", [False, True], ids=["clean", "clipped"])
def test_the_ingest_validates_from_its_blocks_and_agrees_with_the_stored_run(svc, tmp_path, monkeypatch, clip):
    reads = []
    real = validator.load_run
    monkeypatch.setattr(validator, "load_run", lambda path, **kw: (reads.append(kw), real(path, **kw))[1])
    csv = tmp_path / "r.csv"
    _csv(csv, clip=clip)
    res = svc.ingest_now(svc.ingestor.accept_path(csv), RunMeta(rig="r", kind="free"))
    assert res.created and res.warnings == []
    # no read of the run; a column that may be clipped reads its topic alone
    assert reads == ([{"topics": ["/slave/actuators"]}] if clip else [])
    first = svc.validator.validate(res.run_id)
    assert first.cached
    n = len(reads)
    again = svc.validator.validate(res.run_id, force=True)  # the stored run, read block by block
    assert not again.cached and reads[n:] == reads[:n]
    monkeypatch.setattr(svc.validator, "_read_streamed", lambda *a: None)
    whole = svc.validator.validate(res.run_id, force=True)  # the stored run read whole
    assert reads[-1] == {}
    assert [_plain(v) for v in first.verdicts] == [_plain(v) for v in again.verdicts] == [_plain(v) for v in whole.verdicts]
    sat = {v["check_id"]: v["status"] for v in again.verdicts}["integrity.saturation@/slave/actuators"]
    assert sat == ("fail" if clip else "pass")


def test_without_a_kind_the_stored_run_is_read(svc, tmp_path, monkeypatch):
    reads = []
    real = validator.load_run
    monkeypatch.setattr(validator, "load_run", lambda path, **kw: (reads.append(kw), real(path, **kw))[1])
    csv = tmp_path / "r.csv"
    _csv(csv, n=3000)
    res = svc.ingest_now(svc.ingestor.accept_path(csv), RunMeta(rig="r"))
    assert res.created and res.digest is None and reads == [{}]
