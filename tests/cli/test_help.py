"""Every command's help shows each bracketed unit its source spells.

Typer renders help through Rich, which reads ``[s]`` as a markup tag and drops it (and
``[strike]``-like words strike the rest of the line through); a unit must be written
``\\[s]`` to reach the user. This renders every command's help and looks for each one.
"""

from __future__ import annotations

import re
from typing import Any

import pytest
import typer.main
from typer.testing import CliRunner

from shearer_cli.main import app

runner = CliRunner()
#: A bracketed part of a help string as the source spells it: ``\[s]`` or ``[s]``.
BRACKETED = re.compile(r"\\?\[[^\[\]]*\]")


def _commands() -> dict[str, Any]:
    group = typer.main.get_command(app)
    return dict(group.commands)  # type: ignore[attr-defined]


def _flat(text: str) -> str:
    """Rendered help without the panels' borders and line breaks."""
    return " ".join(re.sub(r"[│╭╮╰╯─]", " ", text).split())


def test_every_command_is_checked() -> None:
    assert {"simulate", "estimate", "evaluate", "calibrate", "report", "recover"} <= set(
        _commands())


@pytest.mark.parametrize("name", sorted(_commands()))
def test_help_shows_every_bracketed_unit(name: str) -> None:
    cmd = _commands()[name]
    res = runner.invoke(app, [name, "--help"], terminal_width=400)
    assert res.exit_code == 0, res.output
    shown = _flat(res.output)
    spelled = [p.help for p in cmd.params if getattr(p, "help", None)]
    for text in spelled:
        for token in BRACKETED.findall(text):
            assert token.startswith("\\"), (
                f"{name}: {token!r} in {text!r} is read as Rich markup: write \\{token}")
            want = " ".join(token[1:].split())
            assert want in shown, (name, want)
