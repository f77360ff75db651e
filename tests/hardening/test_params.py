"""Malformed parameter and calibration files: the key and the line are named, exit 3,
for every command that reads them; nothing is written."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from model.params import default_params_path

from .conftest import Invoke, error_line

DEFAULT = default_params_path().read_text()
GOOD_CALIBRATION = """format_version = 1
[gains]
K_eps_c = 1.0e9
K_eps_l = 8.0e8
K_eps_r = 8.0e8
[sigma]
K_eps_c = 1.0e6
K_eps_l = 1.0e6
K_eps_r = 1.0e6
"""


def _line_of(text: str, needle: str) -> int:
    return next(i for i, ln in enumerate(text.splitlines(), 1) if ln.startswith(needle))


PARAMS = [  # (what, edit of the default file, expected in the message)
    ("not TOML", lambda t: t.replace("M_c = 36000.0", "M_c = 36 000.0"),
     f"not valid TOML: .*line {_line_of(DEFAULT, 'M_c =')}"),
    ("text for a number", lambda t: t.replace("M_c = 36000.0", 'M_c = "heavy"'),
     rf"\[chassis\]\.M_c must be a number, got 'heavy', line {_line_of(DEFAULT, 'M_c =')}"),
    ("a negative mass", lambda t: t.replace("M_c = 36000.0", "M_c = -1.0"),
     rf"\[chassis\]\.M_c must be > 0, got -1.0, line {_line_of(DEFAULT, 'M_c =')}"),
    ("an unknown key", lambda t: t.replace("M_c = 36000.0", "M_c = 36000.0\nM_x = 1.0"),
     rf"unknown key \[chassis\]\.M_x, line {_line_of(DEFAULT, 'M_c =') + 1}"),
    ("a missing key", lambda t: t.replace("J_c = 3.1e5", ""),
     r"missing key \[chassis\]\.J_c \(section at line 8\)"),
]


@pytest.mark.parametrize(("what", "edit", "expected"), PARAMS, ids=[p[0] for p in PARAMS])
@pytest.mark.parametrize("command", ["estimate", "simulate"])
def test_malformed_parameter_file(shearer: Invoke, healthy_log: Path, tmp_path: Path,
                                  command: str, what: str, edit: object,
                                  expected: str) -> None:
    import re

    bad = tmp_path / "machine.toml"
    bad.write_text(edit(DEFAULT))  # type: ignore[operator]
    out = tmp_path / "out"
    args = (["estimate", healthy_log, "-o", out, "-q"] if command == "estimate" else
            ["simulate", "--duration", "1", "-o", f"{out}.mcap", "--quiet"])
    line = error_line(shearer(*args, "--params", bad, code=3))
    assert "machine.toml" in line and re.search(expected, line), line
    assert sorted(os.listdir(tmp_path)) == ["machine.toml"]


CALIBRATIONS = [
    ("not TOML", GOOD_CALIBRATION.replace("K_eps_l = 8.0e8", "K_eps_l = 8.0e8 N"),
     "not valid TOML: .*line 4"),
    ("text for a gain", GOOD_CALIBRATION.replace("K_eps_l = 8.0e8", 'K_eps_l = "high"'),
     r"\[gains\]\.K_eps_l must be a number, line 4"),
    ("a missing gain", GOOD_CALIBRATION.replace("K_eps_r = 8.0e8\n", ""),
     r"missing key \[gains\]\.K_eps_r"),
    ("a missing table", GOOD_CALIBRATION.split("[sigma]", maxsplit=1)[0],
     r"missing table \[sigma\]"),
    ("a negative gain", GOOD_CALIBRATION.replace("K_eps_c = 1.0e9", "K_eps_c = -1.0e9"),
     "K_eps_c must be a positive number"),
    ("another format", GOOD_CALIBRATION.replace("format_version = 1", "format_version = 7"),
     "format_version is 7, expected 1"),
]


@pytest.mark.parametrize(("what", "text", "expected"), CALIBRATIONS,
                         ids=[c[0] for c in CALIBRATIONS])
def test_malformed_calibration_file(shearer: Invoke, healthy_log: Path, tmp_path: Path,
                                    what: str, text: str, expected: str) -> None:
    import re

    cal = tmp_path / "cal.toml"
    cal.write_text(text)
    r = shearer("estimate", healthy_log, "-o", tmp_path / "est", "-q", "--calibration", cal,
                code=3)
    assert "cal.toml" in error_line(r) and re.search(expected, error_line(r)), error_line(r)
    assert sorted(os.listdir(tmp_path)) == ["cal.toml"]


def test_parameter_and_calibration_files_that_are_not_files(shearer: Invoke,
                                                            healthy_log: Path,
                                                            tmp_path: Path) -> None:
    for option in ("--params", "--calibration"):
        r = shearer("estimate", healthy_log, "-o", tmp_path / "e", option,
                    tmp_path / "absent.toml", "-q", code=3)
        assert "not found" in error_line(r)


ABSURD = [  # (what, edit of the default file, expected in the message)
    ("100 million vane lines", lambda t: t.replace("vane_lines = 14", "vane_lines = 100000000"),
     rf"\[drum\]\.vane_lines must lie in \[1, 64\] .*got 100000000, line "
     rf"{_line_of(DEFAULT, 'vane_lines =')}"),
    ("a friction of 1e30", lambda t: t.replace("mu = 0.20", "mu = 1e30"),
     r"\[environment\]\.mu must lie in \[0, 1\] .*got 1e\+30"),
    ("a 1 ns simulation step", lambda t: t.replace("step = 1e-3", "step = 1e-9"),
     r"\[simulation\]\.step must lie in"),
    ("a sensor at 1 GHz", lambda t: t.replace("strain_rate = 200.0", "strain_rate = 1e9"),
     r"\[sensors\]\.strain_rate must lie in"),
    ("a face of 1000 km", lambda t: t.replace("face_length = 300.0", "face_length = 1e6"),
     r"\[seam\]\.face_length must lie in"),
]


@pytest.mark.parametrize(("what", "edit", "expected"), ABSURD, ids=[a[0] for a in ABSURD])
@pytest.mark.parametrize("command", ["estimate", "simulate"])
def test_absurd_parameter_values_are_out_of_range(shearer: Invoke, healthy_log: Path,
                                                  tmp_path: Path, command: str, what: str,
                                                  edit: object, expected: str) -> None:
    test_malformed_parameter_file(shearer, healthy_log, tmp_path, command, what, edit,
                                  expected)


@pytest.mark.parametrize("gain", ["1e30", "1e-30", "4.1e9", "800.0"])
@pytest.mark.parametrize("command", ["estimate", "evaluate"])
def test_calibration_gain_far_from_nominal_is_refused(shearer: Invoke, healthy_log: Path,
                                                      tmp_path: Path, gain: str,
                                                      command: str) -> None:
    """Nominal K_eps_l is 8e8: 4.1e9 is just over the factor of 5 (GAIN_FACTOR_MAX); 800 is
    the gain in N per microstrain (a unit error of 1e6)."""
    cal = tmp_path / "cal.toml"
    cal.write_text(GOOD_CALIBRATION.replace("K_eps_l = 8.0e8", f"K_eps_l = {gain}", 1))
    args = (["estimate", healthy_log, "-o", tmp_path / "est", "-q"] if command == "estimate"
            else ["evaluate", healthy_log, "--designs", "step", "-q"])
    r = shearer(*args, "--calibration", cal, code=3)
    assert "[gains].K_eps_l" in error_line(r) and "factor of 5" in error_line(r)
    assert "line 4" in error_line(r)
    assert sorted(os.listdir(tmp_path)) == ["cal.toml"]


def test_calibration_gain_within_range_is_used(shearer: Invoke, healthy_log: Path,
                                               tmp_path: Path) -> None:
    cal = tmp_path / "cal.toml"
    cal.write_text(GOOD_CALIBRATION.replace("K_eps_l = 8.0e8", "K_eps_l = 2.4e9", 1))
    shearer("estimate", healthy_log, "-o", tmp_path / "est", "-q", "--no-smoother",
            "--calibration", cal)
    assert (tmp_path / "est.parquet").exists()


def test_calibrate_writes_no_gain_far_from_nominal(shearer: Invoke, healthy_log: Path,
                                                   tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """A fit that lands a unit error away (strain read as microstrain) is not written:
    `estimate` would refuse the file."""
    from types import SimpleNamespace

    import calibrate.procedure

    fit = SimpleNamespace(calibration=SimpleNamespace(gains=(1.0e9, 8.0e8 * 1e-6, 8.0e8),
                                                      sigma=(1e6, 1e-1, 1e6)))
    monkeypatch.setattr(calibrate.procedure, "fit_log", lambda *_a, **_k: fit)
    r = shearer("calibrate", healthy_log, "-o", tmp_path / "cal.toml", "-q", code=3)
    assert "K_eps_l = 800 is more than a factor of 5" in error_line(r)
    assert "nothing written" in error_line(r)
    assert os.listdir(tmp_path) == []
