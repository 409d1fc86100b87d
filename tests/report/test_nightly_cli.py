"""`mrlab nightly`: exit 1 on a regression, 0 on a clean night, files copied to --out,
bad arguments exit 2 with the parameter named."""

from __future__ import annotations

import argparse
import json

import pytest

from mrlab.cli import nightly


def _main(argv: list[str]) -> int:
    """As mrlab.cli.main does once `mrlab.cli.nightly` is in COMMAND_MODULES."""
    from mrlab.errors import MrlabError

    parser = argparse.ArgumentParser(prog="mrlab")
    nightly.register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (MrlabError, ValueError) as err:
        print(f"mrlab: {err}")
        return 2


@pytest.fixture
def env(monkeypatch, settings):
    monkeypatch.setenv("MRLAB_DATA_DIR", str(settings.data_dir))


def test_exit_code_follows_the_regression(env, seeded, tmp_path, capsys):
    out = tmp_path / "out"
    code = _main(["nightly", "--date", "2026-12-07", "--workers", "1", "--out", str(out), "--format", "json,html"])
    text = capsys.readouterr().out
    assert code == 1 and "1 regression(s)" in text and seeded["bench-a"][5] in text and "drift" in text
    assert sorted(p.name for p in out.iterdir()) == ["2026-12-07.html", "2026-12-07.json"]
    assert json.loads((out / "2026-12-07.json").read_text())["regression"] is True
    assert _main(["nightly", "--date", "2026-12-08", "--workers", "1"]) == 0  # nothing new: a clean night
    assert "0 regression(s)" in capsys.readouterr().out


def test_bad_arguments_name_the_parameter(env, capsys):
    assert _main(["nightly", "--format", "pdf"]) == 2 and "format" in capsys.readouterr().out
    assert _main(["nightly", "--drift", "0"]) == 2 and "fraction" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        _main(["nightly", "--since", "last tuesday"])
    assert "--since" in capsys.readouterr().err
