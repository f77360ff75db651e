"""``shearer simulate`` through typer's CliRunner: exit codes and one-line errors."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from model.params import default_params_path
from shearer_cli.main import app
from sim import DurationError, parse_duration

runner = CliRunner()


def invoke(*args: str) -> tuple[int, str]:
    result = runner.invoke(app, ["simulate", "--quiet", *args])
    return result.exit_code, result.output


def test_writes_a_log(tmp_path: Path) -> None:
    out = tmp_path / "x.mcap"
    code, _ = invoke("--scenario", "plain-coal", "--duration", "1s", "-o", str(out))
    assert code == 0
    assert out.stat().st_size > 10_000
    assert [p.name for p in tmp_path.iterdir()] == ["x.mcap"]


@pytest.mark.parametrize(("args", "code", "message"), [
    (["--scenario", "nope"], 2, "unknown scenario 'nope'"),
    (["--duration", "5parsecs"], 2, "unknown unit"),
    (["--duration", "-3s"], 2, "not a number"),
    (["--duration", "0"], 2, "must be positive"),
    (["--seed", "-1"], 2, "--seed must be >= 0"),
    (["--machine", "-1"], 2, "--machine must be >= 0"),
    (["--machine", "2", "--ideal"], 2, "--machine and --ideal exclude each other"),
])
def test_usage_errors(tmp_path: Path, args: list[str], code: int, message: str) -> None:
    out = tmp_path / "x.mcap"
    got, text = invoke(*args, "-o", str(out))
    assert got == code, text
    assert text.startswith("shearer: error: ") and message in text
    assert text.count("\n") == 1 and "Traceback" not in text
    assert not out.exists()


def test_existing_output_needs_force(tmp_path: Path) -> None:
    out = tmp_path / "x.mcap"
    out.write_bytes(b"keep")
    code, text = invoke("--duration", "1", "-o", str(out))
    assert code == 2 and "exists (use --force" in text
    assert out.read_bytes() == b"keep"
    code, _ = invoke("--scenario", "plain-coal", "--duration", "0.5s", "-o", str(out), "--force")
    assert code == 0 and out.read_bytes()[:8] == b"\x89MCAP0\r\n"


def test_bad_params_file_and_unwritable_output(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(default_params_path().read_text().replace("M_c = 36000.0", "M_c = -1.0"))
    code, text = invoke("--params", str(bad), "-o", str(tmp_path / "x.mcap"))
    assert code == 3 and "[chassis].M_c must be > 0" in text and text.count("\n") == 1
    code, text = invoke("--params", str(tmp_path), "-o", str(tmp_path / "x.mcap"))
    assert code == 3 and "is a directory" in text
    code, text = invoke("--duration", "1", "-o", str(tmp_path / "missing" / "x.mcap"))
    # an unwritable output is a usage error (README exit codes), as for every command
    assert code == 2 and text.startswith("shearer: error: ") and text.count("\n") == 1
    assert not list(tmp_path.glob("**/*.mcap*"))


def test_help_lists_scenarios_and_units() -> None:
    result = runner.invoke(app, ["simulate", "--help"], terminal_width=200)
    assert result.exit_code == 0
    for name in ("plain-coal", "shift", "calibration", "demo"):
        assert name in result.output
    assert "[s]" in result.output


@pytest.mark.parametrize(("text", "seconds"), [
    ("90s", 90.0), ("10min", 600.0), ("8h", 28800.0), ("120", 120.0), ("1.5h", 5400.0),
    (" 2 m ", 120.0), ("0.5", 0.5),
])
def test_parse_duration(text: str, seconds: float) -> None:
    assert parse_duration(text) == seconds


@pytest.mark.parametrize("text", ["", "h", "1e400", "2d", "25h", "1..2s"])
def test_parse_duration_rejects(text: str) -> None:
    with pytest.raises(DurationError, match="duration"):
        parse_duration(text)


@pytest.mark.parametrize(("args", "number", "ideal"), [
    ([], "1", "false"), (["--machine", "4"], "4", "false"), (["--ideal"], "", "true")])
def test_machine_and_ideal_reach_the_truth(tmp_path: Path, args: list[str], number: str,
                                           ideal: str) -> None:
    import json

    from formats import LogReader

    out = tmp_path / "x.mcap"
    code, text = invoke("--scenario", "plain-coal", "--duration", "0.1s", "-o", str(out), *args)
    assert code == 0, text
    with LogReader(out) as r:
        truth = r.metadata["shearer.truth"]
    assert truth["machine_number"] == number and truth["ideal"] == ideal
    assert json.loads(truth["machine"])["ideal"] is (ideal == "true")
