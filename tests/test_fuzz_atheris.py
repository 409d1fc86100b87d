"""The atheris harnesses under fuzz/ run briefly (a few thousand inputs each) on a seed
corpus made here from small valid inputs: a crash (an exception other than mrlab's own
4xx errors) makes the harness exit non-zero and this test fail with its report."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import bench_csv, bench_frame

atheris = pytest.importorskip("atheris")  # the dev extra installs it

ROOT = Path(__file__).resolve().parents[1]
FUZZ_DIR = ROOT / "fuzz"
CONFORMANCE = ROOT.parent / "shared" / "data" / "mcap_conformance"
# Inputs per harness: a few seconds each here (DICOM inputs run the whole SNR analysis);
# MRLAB_ATHERIS_RUNS=100000 for a long local session.
RUNS = {"csv": 3000, "mcap": 2000, "dicom": 1500}
if os.environ.get("MRLAB_ATHERIS_RUNS"):
    RUNS = dict.fromkeys(RUNS, int(os.environ["MRLAB_ATHERIS_RUNS"]))


def csv_seeds() -> dict[str, bytes]:
    frame = bench_frame(30)
    ms = frame.rename(columns={"t_s": "t_ms"}).assign(t_ms=frame.t_s * 1000)
    return {"bench.csv": bench_csv(30), "bench_ms.csv": ms.to_csv(index=False).encode(),
            "bench.tsv": frame.to_csv(index=False, sep="\t").encode(),
            "bench.jsonl": frame.head(10).to_json(orient="records", lines=True).encode()}


def mcap_seeds(tmp: Path) -> dict[str, bytes]:
    """A run MCAP ingested from a small bench CSV, a small ROS 2 bag, plus the smallest
    conformance files."""
    from mrlab.ingest.meta import RunMeta
    from mrlab.services.ingest import Ingestor
    from mrlab.store.catalog import Catalog
    from mrlab.store.files import LocalStore
    from tests.ros2_bags import write_bag

    cat = Catalog(f"sqlite:///{tmp}/c.sqlite")
    try:
        ing = Ingestor(cat, LocalStore(tmp / "data"))
        src = tmp / "seed.csv"
        src.write_bytes(bench_csv(50))
        res = ing.ingest(ing.accept_path(src), RunMeta(rig="seed"))
        out = {"run.mcap": ing.store.run_path(res.run_id).read_bytes(), "ros2.mcap": write_bag(8, chunk_size=2048)}
    finally:
        cat.dispose()
    if CONFORMANCE.is_dir():
        for p in sorted(CONFORMANCE.rglob("*.mcap"), key=lambda p: p.stat().st_size)[:6]:
            out[p.name] = p.read_bytes()
    return out


def dicom_seeds() -> dict[str, bytes]:
    """A synthetic 128x128 MR phantom that ingests as a scan run, and pydicom's MR_small."""
    import pydicom
    from pydicom.data import get_testdata_file
    from pydicom.dataset import Dataset, FileMetaDataset
    from pydicom.uid import ExplicitVRLittleEndian, MRImageStorage

    n = 128
    yy, xx = np.mgrid[:n, :n]
    disc = (yy - n / 2) ** 2 + (xx - n / 2) ** 2 <= 56**2
    rng = np.random.default_rng(0)
    px = np.abs(1000.0 * disc + rng.normal(0, 20, (n, n)) + 1j * rng.normal(0, 20, (n, n)))
    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = MRImageStorage
    meta.MediaStorageSOPInstanceUID = "1.2.3.4.5.1"
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    ds = Dataset()
    ds.file_meta = meta
    ds.SOPClassUID, ds.SOPInstanceUID = MRImageStorage, "1.2.3.4.5.1"
    ds.StudyInstanceUID, ds.SeriesInstanceUID = "1.2.3.4", "1.2.3.4.5"
    ds.Modality, ds.Manufacturer, ds.SeriesNumber, ds.InstanceNumber = "MR", "FUZZ", 1, 1
    ds.AcquisitionDate, ds.AcquisitionTime = "20240102", "101500"
    ds.ScanningSequence, ds.SequenceVariant = "SE", "NONE"
    ds.RepetitionTime, ds.EchoTime, ds.FlipAngle, ds.NumberOfAverages = 500, 20, 90, 1
    ds.PixelBandwidth, ds.MagneticFieldStrength, ds.SliceThickness = 130, 1.5, 5
    ds.PixelSpacing = [1.5, 1.5]
    ds.ImageOrientationPatient, ds.ImagePositionPatient = [1, 0, 0, 0, 1, 0], [-96, -96, 0]
    ds.Rows = ds.Columns = n
    ds.SamplesPerPixel, ds.PhotometricInterpretation = 1, "MONOCHROME2"
    ds.BitsAllocated, ds.BitsStored, ds.HighBit, ds.PixelRepresentation = 16, 16, 15, 0
    ds.PixelData = np.round(px).astype("<u2").tobytes()
    buf = io.BytesIO()
    ds.save_as(buf, enforce_file_format=True)
    out = {"phantom.dcm": buf.getvalue()}
    small = get_testdata_file("MR_small.dcm", download=False)
    if small:
        out["MR_small.dcm"] = Path(small).read_bytes()
    assert pydicom.dcmread(io.BytesIO(out["phantom.dcm"])).pixel_array.shape == (n, n)
    return out


def test_synthetic_dicom_seed_is_a_run(tmp_path):
    """The DICOM seed reaches the end of the scan ingest (so mutations start deep)."""
    sys.path.insert(0, str(FUZZ_DIR))
    try:
        import _targets
    finally:
        sys.path.remove(str(FUZZ_DIR))
    _targets.dicom(dicom_seeds()["phantom.dcm"])  # no error: a run was written
    _targets.tabular(csv_seeds()["bench.csv"])


@pytest.mark.parametrize("harness", ["csv", "mcap", "dicom"])
def test_harness_finds_no_crash(harness, tmp_path):
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    seeds = {"csv": csv_seeds, "dicom": dicom_seeds, "mcap": lambda: mcap_seeds(tmp_path)}[harness]()
    for name, data in seeds.items():
        (corpus / name).write_bytes(data)
    max_len = max(len(d) for d in seeds.values())
    # libFuzzer's RSS guard reads the peak RSS, which Linux carries across fork and exec:
    # the child starts at this (pytest) process's peak, so the 2 GB budget goes on top
    import resource

    rss_limit_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // 1024 + 2048
    cmd = [sys.executable, str(FUZZ_DIR / f"fuzz_{harness}.py"), f"-runs={RUNS[harness]}", "-seed=1",
           f"-max_len={max_len}", "-timeout=20", f"-rss_limit_mb={rss_limit_mb}", f"-max_total_time={max(60, RUNS[harness] // 50)}",
           f"-artifact_prefix={tmp_path}/", str(corpus)]
    proc = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=max(180, RUNS[harness] // 25),
                          env={**os.environ, "PYTHONWARNINGS": "ignore"})
    report = (proc.stdout + proc.stderr)[-6000:]
    assert proc.returncode == 0, f"{harness} harness crashed:\n{report}"
    assert "DONE" in report, report
