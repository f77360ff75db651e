"""Parameter files: valid once loaded, clear errors naming file, key and line."""

from __future__ import annotations

import math
import re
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
    path = write_variant(tmp_path, "format_version = 3", "format_version = 99")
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


def _strip_sections(text: str, names: tuple[str, ...]) -> str:
    """The file without the named sections (header to the next header)."""
    out, skip = [], False
    for line in text.splitlines(keepends=True):
        header = re.match(r"^\[([^\]]+)\]", line.strip())
        if header:
            skip = header.group(1) in names
        if not skip:
            out.append(line)
    return "".join(out)


V3_SECTIONS = ("tolerance", "sensor_tolerance", "temperature")


def test_a_format_2_file_loads_with_the_built_in_tolerances(tmp_path: Path) -> None:
    text = default_params_path().read_text().replace("format_version = 3", "format_version = 2")
    old = tmp_path / "v2.toml"
    old.write_text(_strip_sections(text, V3_SECTIONS).replace("M_c = 36000.0", "M_c = 30000.0"))
    p, builtin = load_params(old), load_params()
    assert p.format_version == 2 and p.chassis.M_c == 30000.0
    assert p.tolerance == builtin.tolerance
    assert p.sensor_tolerance == builtin.sensor_tolerance
    assert p.temperature == builtin.temperature
    # a format-2 file that holds a format-3 section is an error, not silently read
    mixed = tmp_path / "mixed.toml"
    mixed.write_text(text)
    with pytest.raises(ParamsError, match=r"unknown section \[tolerance\] \(format_version 3"):
        load_params(mixed)


def test_a_format_3_file_needs_its_tolerances(tmp_path: Path) -> None:
    path = tmp_path / "v3.toml"
    path.write_text(_strip_sections(default_params_path().read_text(), ("sensor_tolerance",)))
    with pytest.raises(ParamsError, match=r"missing section \[sensor_tolerance\]"):
        load_params(path)


def test_bad_tolerances_name_section_key_and_line(tmp_path: Path) -> None:
    path = write_variant(tmp_path, "M_c = 0.03", "M_c = -0.03")
    with pytest.raises(ParamsError, match=r"\[tolerance\]\.M_c must be >= 0, got -0\.03, line"):
        load_params(path)
    path = write_variant(tmp_path, "mu_max = 0.30", "mu_max = 0.10")
    with pytest.raises(ParamsError, match=r"\[tolerance\]\.mu_max must exceed mu_min"):
        load_params(path)
    path = write_variant(tmp_path, "mu = 0.20", "mu = 0.35")
    with pytest.raises(ParamsError, match=r"\[environment\]\.mu 0\.35 must lie inside "
                                          r"\[tolerance\]\.mu_min\.\.mu_max.*line"):
        load_params(path)
    path = write_variant(tmp_path, "strain_tempco_max = 5.0", "strain_tempco_max = 0.5")
    with pytest.raises(ParamsError, match=r"\[sensor_tolerance\]\.strain_tempco_max must be"):
        load_params(path)


def test_the_estimators_view_of_the_tolerances() -> None:
    """Nominal value and 1-sigma per parameter, gain and zero sigma per transducer (SI),
    as physics.md's table states them."""
    p = load_params()
    tol = p.parameter_tolerances()
    assert tol["M_c"].nominal == 36000.0 and tol["M_c"].sd == pytest.approx(0.03 * 36000.0)
    assert tol["J_c"].sd == pytest.approx(0.10 * 3.1e5)
    assert tol["M_h"].sd == pytest.approx(0.20 * 40000.0)
    assert tol["L_r"].sd == pytest.approx(0.01) and tol["P"].sd == pytest.approx(0.01)
    assert tol["K_r"].sd == pytest.approx(0.05 * 1.3)
    assert set(tol) == {"M_c", "M_a", "J_c", "J_a", "J_d", "M_h", "P", "Q", "L_r", "S_s",
                        "R_s", "R_h", "L_theta", "K_r", "K_theta", "mu"}
    # friction: median 0.20 in 0.15-0.30; the sd of that distribution, below the sd of a
    # uniform spread over the whole range (0.15 / sqrt(12) = 0.043)
    assert tol["mu"].nominal == 0.20 and 0.03 < tol["mu"].sd < 0.15 / math.sqrt(12.0)
    tr = p.transducer_tolerances()
    assert tr["drive_torque"].gain_sd == 0.03
    assert tr["drive_torque"].zero_sd == pytest.approx(0.005 * 1.72e5)
    assert tr["haulage_force"].zero_sd == pytest.approx(0.005 * 4.0e5)
    assert tr["cylinder_moment"].gain_sd == 0.02
    assert tr["arm_angle"].zero_sd == pytest.approx(math.radians(0.2), rel=1e-3)
    assert tr["inclinometer"].zero_sd == pytest.approx(math.radians(0.1), rel=1e-3)
    assert tr["accelerometer"].zero_sd == pytest.approx(2e-3 * 9.81)
    assert tr["accelerometer"].gain_sd == 0.005
    assert tr["gyro"].zero_sd == pytest.approx(math.radians(0.05), rel=1e-3)
    assert tr["strain"].zero_sd == 20.0 and 1.0 < tr["strain"].drift_sd < 5.0
