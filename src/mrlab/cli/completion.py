"""`mrlab completion bash|zsh|fish`: the shell completion script (click's own), to source
from the shell's start-up file, e.g. `eval "$(mrlab completion bash)"`."""

from __future__ import annotations

import click
from click.shell_completion import get_completion_class

from mrlab.cli.common import emit, json_option


@click.command("completion")
@click.argument("shell", type=click.Choice(["bash", "zsh", "fish"]))
@json_option
def completion(shell: str, as_json: bool) -> int:
    """Print the completion script for SHELL; add `eval "$(mrlab completion SHELL)"` to
    ~/.bashrc or ~/.zshrc (fish: `mrlab completion fish > ~/.config/fish/completions/mrlab.fish`)."""

    from mrlab.cli.main import cli  # deferred: start-up of mrlab completion (issue 19)

    cls = get_completion_class(shell)
    assert cls is not None  # the choices are click's built-in shells
    script = cls(cli, {}, "mrlab", "_MRLAB_COMPLETE").source()
    emit({"shell": shell, "script": script}, as_json, lambda: [script])
    return 0
