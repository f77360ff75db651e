"""`shearer calibrate` as a command: exit codes and one-line messages (the successful
run is in test_procedure.py, on a log without /truth)."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from shearer_cli.main import app

runner = CliRunner()


def _run(*args: str) -> tuple[int, str]:
    res = runner.invoke(app, ["calibrate", *args])
    return res.exit_code, res.stderr


def test_help_states_units_and_options() -> None:
    res = runner.invoke(app, ["calibrate", "--help"], terminal_width=200)
    assert res.exit_code == 0
    for text in ("--params", "--output", "--force", "--json", "N per unit strain"):
        assert text in res.output


def test_missing_log_is_exit_3(tmp_path: Path) -> None:
    code, err = _run(str(tmp_path / "nope.mcap"), "-o", str(tmp_path / "c.toml"))
    assert code == 3
    assert err.startswith("shearer: error: ") and "nope.mcap" in err
    assert err.count("\n") == 1
    assert not (tmp_path / "c.toml").exists()


def test_not_a_log_is_exit_3(tmp_path: Path) -> None:
    bad = tmp_path / "notes.mcap"
    bad.write_text("not an mcap file\n")
    code, err = _run(str(bad), "-o", str(tmp_path / "c.toml"))
    assert code == 3 and err.startswith("shearer: error: ") and err.count("\n") == 1


def test_existing_output_is_exit_2(tmp_path: Path, short_logs: dict[str, Path]) -> None:
    out = tmp_path / "c.toml"
    out.write_text("old")
    code, err = _run(str(short_logs["flitting"]), "-o", str(out))
    assert code == 2 and "already exists (use --force" in err
    assert out.read_text() == "old"


def test_missing_manoeuvre_is_exit_3_and_named(tmp_path: Path,
                                               short_logs: dict[str, Path]) -> None:
    code, err = _run(str(short_logs["plain-coal"]), "-o", str(tmp_path / "c.toml"))
    assert code == 3
    assert "missing manoeuvres: flitting with both drums stopped" in err
    assert "load-share steps while flitting" in err and err.count("\n") == 1
    assert not (tmp_path / "c.toml").exists()


def test_bad_params_is_exit_3(tmp_path: Path, short_logs: dict[str, Path]) -> None:
    params = tmp_path / "p.toml"
    params.write_text("format_version = 2\nname = 'x'\n")
    code, err = _run(str(short_logs["flitting"]), "--params", str(params),
                     "-o", str(tmp_path / "c.toml"))
    assert code == 3 and "p.toml" in err and err.count("\n") == 1
