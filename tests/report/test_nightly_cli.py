"""`mrlab nightly`: exit 1 on a regression, 0 on a clean night, files copied to --out,
bad arguments exit 2 with the parameter named."""

from __future__ import annotations

import json

import pytest

from mrlab.cli import exits
from mrlab.cli.main import main


def _main(argv: list[str]) -> int:
    """The `mrlab` entry point (errors print one line on stderr)."""
    return main(argv)


@pytest.fixture
def env(monkeypatch, settings):
    monkeypatch.setenv("MRLAB_DATA_DIR", str(settings.data_dir))


def test_exit_code_follows_the_regression(env, seeded, tmp_path, capsys):
    out = tmp_path / "out"
    code = _main(["nightly", "--date", "2026-12-07", "--workers", "1", "--out", str(out), "--format", "json,html"])
    text = capsys.readouterr().out
    assert code == exits.SPEC_FAILED and "1 regression(s)" in text and seeded["bench-a"][5] in text and "drift" in text
    assert sorted(p.name for p in out.iterdir()) == ["2026-12-07.html", "2026-12-07.json"]
    assert json.loads((out / "2026-12-07.json").read_text())["regression"] is True
    assert _main(["nightly", "--date", "2026-12-08", "--workers", "1"]) == 0  # nothing new: a clean night
    assert "0 regression(s)" in capsys.readouterr().out


def test_bad_arguments_name_the_parameter(env, capsys):
    assert _main(["nightly", "--format", "pdf"]) == exits.BAD_INPUT and "format" in capsys.readouterr().err
    assert _main(["nightly", "--drift", "0"]) == exits.BAD_INPUT and "fraction" in capsys.readouterr().err
    assert _main(["nightly", "--since", "last tuesday"]) == exits.USAGE
    assert "--since" in capsys.readouterr().err
