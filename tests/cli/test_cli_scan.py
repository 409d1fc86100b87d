"""`mrlab ingest DIR/` of a DICOM folder (a subprocess, as a radiographer runs it) prints
the scan's results as a table; `--json` and `mrlab runs show` give the same numbers."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "mr_snr"


def mrlab(env, *args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mrlab.cli.main", *args], env=env, capture_output=True, text=True,
                          timeout=300)


@pytest.fixture
def env(tmp_path):
    if not (SHARED / "GE").is_dir():
        pytest.skip("../shared/data/mr_snr/GE is not present (hazen's phantom pair)")
    return {**os.environ, "MRLAB_DATA_DIR": str(tmp_path / "data"), "MRLAB_AUTO_VALIDATE": "false"}


def test_ingest_a_folder_prints_the_results_table(env, tmp_path):
    folder = tmp_path / "export"
    shutil.copytree(SHARED / "GE", folder)
    (folder / "README.txt").write_text("exported from the console")
    p = mrlab(env, "ingest", f"{folder}/", "--rig", "scanner-1", "--configuration", "baseline")
    assert p.returncode == 0, p.stderr
    out = p.stdout
    assert "scan: GE MEDICAL SYSTEMS SIGNA Explorer 1.5 T, coil HEAD, baseline" in out
    for method in ("subtraction", "smoothed", "single_image"):
        assert f"  {method}  " in out
    assert "signal_mean" in out and "noise_sd" in out and "centre_row_px" in out and "normalisation_factor" in out
    assert "README.txt: not DICOM, left out" in out
    assert "lengths_mm" in out

    j = mrlab(env, "ingest", str(folder), "--rig", "scanner-1", "--configuration", "baseline", "--json")
    assert j.returncode == 0, j.stderr
    body = json.loads(j.stdout)
    assert body["created"] is False  # the same files: the same bundle, the same run
    scan = body["run"]["scan"]
    sub = scan["pairs"][0]["subtraction"]["snr"]
    assert f"{sub:.5g}" in out  # the table shows the number the JSON holds

    show = mrlab(env, "runs", "show", body["run_id"], "--json")
    assert show.returncode == 0 and json.loads(show.stdout)["scan"] == scan
    table = mrlab(env, "runs", "show", body["run_id"])
    assert table.returncode == 0 and f"{sub:.5g}" in table.stdout and "scan results" in table.stdout


def test_a_folder_without_dicom_is_refused(env, tmp_path):
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "a.txt").write_text("x")
    p = mrlab(env, "ingest", str(tmp_path / "notes"), "--rig", "r")
    assert p.returncode == 4 and "no DICOM file" in p.stderr  # bad input (mrlab.cli.exits)
