"""`mrlab fit`, `mrlab reproduce` and `mrlab simulate --monte-carlo` from the command line."""

from __future__ import annotations

import json

import pytest

from mrlab.cli.main import main


@pytest.fixture
def env(tmp_path, monkeypatch):
    monkeypatch.setenv("MRLAB_DATA_DIR", str(tmp_path / "data"))
    return tmp_path


def test_fit_writes_twin_and_recording(env, capsys):
    assert main(["simulate", "--protocol", "trapezoid", "--seed", "3", "--json"]) == 0
    run_id = json.loads(capsys.readouterr().out)["run_id"]
    rrd = env / "twin.rrd"
    assert main(["fit", run_id, "--workers", "1", "--json", "--rrd", str(rrd)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["run_id"] == run_id and out["twin_run_id"].startswith("run_") and rrd.stat().st_size > 1000
    est = {e["name"]: e for e in out["fit"]["estimates"]}
    assert est["angulation_coulomb_n"]["identifiable"] and not est["insertion_coulomb_n"]["identifiable"]
    assert main(["fit", run_id, "--workers", "1"]) == 0  # a second twin, table output
    text = capsys.readouterr().out
    assert "angulation_coulomb_n" in text and "unidentifiable" in text
    assert main(["fit", "run_nope"]) == 3  # not found (mrlab.cli.exits)


def test_monte_carlo_and_reproduce(env, capsys):
    assert main(["simulate", "--protocol", "chirp", "--monte-carlo", "2", "--workers", "1", "--json"]) == 0
    mc = json.loads(capsys.readouterr().out)
    d = mc["figures"]["frequency_response.delay"]
    assert mc["n"] == 2 and d["n"] == 2 and d["p5"] <= d["median"] <= d["p95"] and not mc["errors"]
    out = env / "rep"
    assert main(["reproduce", "--draws", "1", "--lengths-ft", "40", "--protocols", "chirp", "--workers", "1",
                 "--out", str(out), "--json"]) == 0
    assert (out / "reproduction.html").is_file()
    rep = json.loads((out / "reproduction.json").read_text())
    assert any(r["check_id"] == "frequency_response.bandwidth" and r["simulated"]["n"] == 1 for r in rep["figures"])
    capsys.readouterr()
    assert main(["reproduce", "--lengths-ft", "20"]) == 4  # refused input, naming the field
    assert "lengths_ft" in capsys.readouterr().err
