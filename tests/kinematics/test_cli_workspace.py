"""`mrlab workspace`: writes the map and the Rerun recording, prints coverage."""

from __future__ import annotations

import numpy as np
import pytest

from mrlab.cli import workspace


def _run(argv):
    """The command's own function, errors raised (not turned into exit statuses)."""
    return workspace.workspace.main(argv, standalone_mode=False)


def test_workspace_writes_npz_and_rrd_and_reports_coverage(tmp_path, capsys):
    out, rrd = tmp_path / "map.npz", tmp_path / "map.rrd"
    rc = _run(["--out", str(out), "--rrd", str(rrd), "--voxel-mm", "4", "--q-step-mm", "2",
               "--coverage-voxel-mm", "5"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "liver coverage (K2" in text and "workspace map:" in text
    data = np.load(out)
    assert {"origin_m", "voxel_m", "dims", "ijk", "counts", "log_density", "arch_angles_rad"} <= set(data.files)
    assert data["log_density"].max() == 0.0 and len(data["ijk"]) == len(data["counts"]) > 100
    assert np.degrees(data["arch_angles_rad"]).round().tolist() == [-20.0, 0.0, 20.0]
    assert rrd.stat().st_size > 10_000


def test_workspace_refuses_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="arch_angles_rad"):
        _run(["--arch-deg", "45", "--voxel-mm", "5"])
    with pytest.raises(ValueError, match="arch_angles_rad"):
        _run(["--arch-deg=-20,45", "--voxel-mm", "5"])
    with pytest.raises(ValueError, match="voxel_m must be > 0"):
        _run(["--voxel-mm", "0"])
    with pytest.raises(OSError):
        _run(["--geometry", str(tmp_path / "missing.toml")])


def test_workspace_arch_sweep(capsys):
    assert _run(["--arch-sweep-deg", "10", "--voxel-mm", "5", "--q-step-mm", "2.5", "--coverage-voxel-mm", "6"]) == 0
    text = capsys.readouterr().out
    assert "arch -20, -10, +0, +10, +20 deg" in text
    with pytest.raises(ValueError, match="--arch-sweep-deg must be > 0"):
        _run(["--arch-sweep-deg", "0"])


def test_workspace_through_the_mrlab_entry_point(capsys):
    # errors print one line and exit with their status (mrlab.cli.exits)
    from mrlab.cli import main as cli_main

    assert "workspace" in cli_main.COMMANDS
    assert cli_main.main(["workspace", "--voxel-mm", "0"]) == 4  # bad input
    assert "voxel_m must be > 0" in capsys.readouterr().err
