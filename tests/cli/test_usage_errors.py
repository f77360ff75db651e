"""Usage errors are one line, ``shearer: error: ...``, exit 2, for every command.

Typer draws them as a multi-line Rich box by default; the README promises one line on
stderr that names what is wrong. Each command is given an option it does not have, and
each a bad value or a missing argument where it takes one.
"""

from __future__ import annotations

from typing import Any

import pytest
import typer.main
from typer.testing import CliRunner

from shearer_cli.main import app

runner = CliRunner()
#: The commands that run for long (a progress bar): each has --quiet and -q.
LONG = ("simulate", "estimate", "calibrate", "evaluate", "report")


def _commands() -> dict[str, Any]:
    group = typer.main.get_command(app)
    return dict(group.commands)  # type: ignore[attr-defined]


def _one_error_line(args: list[str]) -> str:
    res = runner.invoke(app, args)
    assert res.exit_code == 2, (args, res.output)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, (args, res.stderr)
    assert lines[0].startswith("shearer: error: "), lines[0]
    assert not set("╭╮╰╯│─") & set(lines[0])
    assert res.stdout == ""
    return lines[0]


@pytest.mark.parametrize("name", sorted(_commands()))
def test_unknown_option_is_one_line(name: str) -> None:
    line = _one_error_line([name, "--no-such-option", "x"])
    assert "--no-such-option" in line and f"{name}:" in line


@pytest.mark.parametrize(("args", "says"), [
    (["simulate", "--seed", "abc"], "'--seed'"),
    (["report", "x.parquet", "--fail-on", "nothing"], "unknown event kind 'nothing'"),
    (["report"], "Missing argument 'INPUT'"),
    (["report", "x.parquet", "--tz"], "'--tz' requires an argument"),
    (["no-such-command"], "No such command 'no-such-command'"),
])
def test_bad_value_or_missing_argument_is_one_line(args: list[str], says: str) -> None:
    assert says in _one_error_line(args)


@pytest.mark.parametrize("name", LONG)
def test_long_commands_take_quiet(name: str) -> None:
    opts = {o for p in _commands()[name].params for o in getattr(p, "opts", [])}
    assert {"--quiet", "-q"} <= opts, name


def test_help_and_version_still_exit_0() -> None:
    assert runner.invoke(app, ["--version"]).exit_code == 0
    res = runner.invoke(app, ["report", "--help"])
    assert res.exit_code == 0 and "--face-origin" in res.stdout


def test_shell_completion_is_offered() -> None:
    res = runner.invoke(app, ["--help"])
    assert "--install-completion" in res.stdout and "--show-completion" in res.stdout
