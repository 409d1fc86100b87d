"""The `mrlab` command as a shell user meets it: --version, fast --help, --json on every
command, distinct documented exit statuses, completion, progress bars, quiet broken pipes."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import click
import pytest

from mrlab import __version__
from mrlab.cli import exits
from mrlab.cli.main import COMMANDS, cli, main
from tests.helpers import bench_csv

README = Path(__file__).resolve().parents[2] / "README.md"


def _run(*args, env=None, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mrlab.cli.main", *args], capture_output=True, text=True,
                          timeout=300, env={**os.environ, **(env or {})}, **kw)


def _commands(group: click.Group, ctx: click.Context, prefix: str = ""):
    for name in group.list_commands(ctx):
        cmd = group.get_command(ctx, name)
        if isinstance(cmd, click.Group):
            yield from _commands(cmd, ctx, f"{prefix}{name} ")
        else:
            yield f"{prefix}{name}", cmd


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"mrlab {__version__}"
    assert main(["-V"]) == 0


def test_help_imports_no_science_stack():
    code = ("import sys; from mrlab.cli.main import main; rc = main(['--help']); "
            "heavy = [m for m in ('numpy', 'scipy', 'pandas', 'fastapi', 'sqlalchemy', 'rerun') if m in sys.modules]; "
            "print(rc, heavy, file=sys.stderr)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.stderr.strip().splitlines()[-1] == "0 []", p.stderr
    assert all(name in p.stdout for name in COMMANDS)


def test_every_command_takes_json_and_documents_every_option():
    ctx = click.Context(cli, info_name="mrlab")
    seen = 0
    for path, cmd in _commands(cli, ctx):
        seen += 1
        names = {o for p in cmd.params for o in getattr(p, "opts", [])}
        assert "--json" in names, f"mrlab {path} has no --json"
        for p in cmd.params:
            if isinstance(p, click.Option):
                assert p.help, f"mrlab {path} {p.opts[0]} has no help"
    assert seen >= 20


def test_exit_statuses_are_distinct_and_in_the_readme():
    codes = [v for k, v in vars(exits).items() if k.isupper() and isinstance(v, int)]
    assert len(codes) == len(set(codes)) == len(exits.MEANINGS)
    readme = README.read_text()
    for code in exits.MEANINGS:
        assert re.search(rf"^\| {code} \|", readme, re.M), f"exit status {code} is not in the README's table"
    assert exits.of_status(404) == exits.NOT_FOUND and exits.of_status(422) == exits.BAD_INPUT
    assert exits.of_status(409) == exits.CONFLICT and exits.of_status(503) == exits.UNAVAILABLE


def test_usage_errors_exit_2(capsys):
    assert main(["nope"]) == exits.USAGE
    assert "No such command 'nope'" in capsys.readouterr().err
    assert main(["simulate", "--protocol", "nope"]) == exits.USAGE
    assert "'nope' is not one of" in capsys.readouterr().err
    assert main(["runs", "ls", "--limit", "0"]) == exits.USAGE


def test_completion_script_and_completions():
    p = _run("completion", "bash")
    assert p.returncode == 0 and "_MRLAB_COMPLETE=bash_complete" in p.stdout, p.stderr
    env = {"_MRLAB_COMPLETE": "bash_complete", "COMP_WORDS": "mrlab ru", "COMP_CWORD": "1"}
    done = _run(env=env)
    assert "plain,runs" in done.stdout.splitlines(), done.stdout
    env = {"_MRLAB_COMPLETE": "bash_complete", "COMP_WORDS": "mrlab simulate --protocol chi", "COMP_CWORD": "3"}
    assert "plain,chirp" in _run(env=env).stdout.splitlines()


@pytest.mark.parametrize("argv", [["--help"], ["completion", "bash"], ["runs", "ls"]])
def test_a_closed_pipe_is_quiet(tmp_path, argv):
    """`mrlab ... | head`: the reader is gone before the command writes; no traceback, no
    "[Errno 32] Broken pipe", the status of a process a SIGPIPE ended."""
    p = subprocess.Popen([sys.executable, "-m", "mrlab.cli.main", *argv], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, env={**os.environ, "MRLAB_DATA_DIR": str(tmp_path / "data")})
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == exits.BROKEN_PIPE and err == "", err


def test_a_pipe_closed_mid_output_is_quiet(capsys, monkeypatch):
    class Closed:
        def write(self, s):
            raise BrokenPipeError(32, "Broken pipe")

        def flush(self):
            raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(sys, "stdout", Closed())
    assert main(["completion", "zsh"]) == exits.BROKEN_PIPE
    assert capsys.readouterr().err == ""


def test_progress_bar_on_ingest_and_export(tmp_path):
    env = {"MRLAB_DATA_DIR": str(tmp_path / "data"), "MRLAB_PROGRESS": "always", "MRLAB_AUTO_VALIDATE": "false"}
    csv = tmp_path / "run.csv"
    csv.write_bytes(bench_csv(20_000))
    p = _run("ingest", str(csv), "--rig", "r", "--json", env=env)
    assert p.returncode == 0, p.stderr
    run_id = json.loads(p.stdout)["run_id"]  # stdout holds only the JSON
    assert "run.csv ingest" in p.stderr and "100%" in p.stderr
    e = _run("runs", "export", run_id, "--out", str(tmp_path / "r.mcap"), env=env)
    assert e.returncode == 0 and f"{run_id} export" in e.stderr and "100%" in e.stderr, e.stderr
    quiet = _run("--progress", "never", "runs", "export", run_id, "--out", str(tmp_path / "r2.mcap"), env=env)
    assert quiet.returncode == 0 and quiet.stderr == ""


@pytest.mark.parametrize("argv", [["runs", "ls"], ["token", "ls"], ["runs", "ls", "--sort", "rig"]])
def test_json_is_one_document(tmp_path, monkeypatch, capsys, argv):
    monkeypatch.setenv("MRLAB_DATA_DIR", str(tmp_path / "data"))
    assert main([*argv, "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == []


def test_unknown_sort_key_is_bad_input(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("MRLAB_DATA_DIR", str(tmp_path / "data"))
    assert main(["runs", "ls", "--sort", "colour"]) == exits.BAD_INPUT
    assert "unknown sort key 'colour'" in capsys.readouterr().err
