"""Parameter files: valid once loaded, clear errors naming file, key and line."""

from __future__ import annotations

from pathlib import Path

import pytest

from model.params import ParamsError, default_params_path, load_params


def write_variant(tmp_path: Path, old: str, new: str) -> Path:
    text = default_params_path().read_text()
    assert old in text
    path = tmp_path / "machine.toml"
    path.write_text(text.replace(old, new, 1))
    return path


def test_defaults_load_and_are_frozen() -> None:
    p = load_params()
    assert p.chassis.M_c == 36000.0
    with pytest.raises(AttributeError):
        p.chassis.M_c = 1.0  # type: ignore[misc]


def test_negative_mass_names_key_and_line(tmp_path: Path) -> None:
    path = write_variant(tmp_path, "M_c = 36000.0", "M_c = -36000.0")
    with pytest.raises(ParamsError, match=r"machine\.toml.*\[chassis\]\.M_c must be > 0.*line 9"):
        load_params(path)


def test_missing_key_is_named(tmp_path: Path) -> None:
    path = write_variant(tmp_path, "J_d = 8000.0", "")
    with pytest.raises(ParamsError, match=r"missing key \[arm\]\.J_d"):
        load_params(path)


def test_unknown_key_and_bad_toml(tmp_path: Path) -> None:
    path = write_variant(tmp_path, "J_d = 8000.0", "J_d = 8000.0\nJ_x = 1.0")
    with pytest.raises(ParamsError, match=r"unknown key \[arm\]\.J_x, line"):
        load_params(path)
    bad = tmp_path / "bad.toml"
    bad.write_text("format_version = 2\n[chassis\nM_c = 1\n")
    with pytest.raises(ParamsError, match=r"bad\.toml: not valid TOML.*line 2"):
        load_params(bad)


def test_wrong_version_missing_file_and_directory(tmp_path: Path) -> None:
    path = write_variant(tmp_path, "format_version = 2", "format_version = 99")
    with pytest.raises(ParamsError, match="format_version is 99"):
        load_params(path)
    with pytest.raises(ParamsError, match="not found"):
        load_params(tmp_path / "nope.toml")
    with pytest.raises(ParamsError, match="is a directory"):
        load_params(tmp_path)


def test_non_number_is_rejected(tmp_path: Path) -> None:
    path = write_variant(tmp_path, "mu = 0.20", 'mu = "high"')
    with pytest.raises(ParamsError, match=r"\[environment\]\.mu must be a number"):
        load_params(path)
