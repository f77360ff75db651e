"""The calibration file: a small, human-readable TOML with the fitted strain gains."""

from __future__ import annotations

import math
import os
import re
import tempfile
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import CalibrationFileError

__all__ = ["CALIBRATION_FORMAT", "Calibration", "read_calibration", "write_calibration"]

CALIBRATION_FORMAT = 1
GAIN_NAMES = ("K_eps_c", "K_eps_l", "K_eps_r")


@dataclass(frozen=True, slots=True)
class Calibration:
    """Strain gains K_eps [N per unit strain] with standard deviations and provenance."""

    gains: tuple[float, float, float]
    sigma: tuple[float, float, float]
    source: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name, g, s in zip(GAIN_NAMES, self.gains, self.sigma, strict=True):
            if not (math.isfinite(g) and g > 0):
                raise CalibrationFileError(f"{name} must be a positive number, got {g!r}")
            if not (math.isfinite(s) and s >= 0):
                raise CalibrationFileError(f"sigma of {name} must be >= 0, got {s!r}")


def _line(text: str, table: str, key: str) -> str:
    current = None
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        m = re.match(r"^\[([^\]]+)\]", line)
        if m:
            current = m.group(1).strip()
        elif current == table and re.match(rf"^{key}\s*=", line):
            return f", line {n}"
    return ""


def read_calibration(path: Path) -> Calibration:
    """Read a calibration file; a missing table or key names it (and the line)."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError as err:
        raise CalibrationFileError(f"{path}: calibration file not found") from err
    except IsADirectoryError as err:
        raise CalibrationFileError(f"{path}: is a directory, expected a calibration file") from err
    except (OSError, UnicodeDecodeError) as err:
        raise CalibrationFileError(f"{path}: cannot read ({err})") from err
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise CalibrationFileError(f"{path}: not valid TOML: {err}") from err
    if data.get("format_version") != CALIBRATION_FORMAT:
        raise CalibrationFileError(
            f"{path}: format_version is {data.get('format_version')!r}, expected "
            f"{CALIBRATION_FORMAT}")
    values: dict[str, list[float]] = {"gains": [], "sigma": []}
    for table in ("gains", "sigma"):
        t = data.get(table)
        if not isinstance(t, dict):
            raise CalibrationFileError(f"{path}: missing table [{table}]")
        for key in GAIN_NAMES:
            if key not in t:
                raise CalibrationFileError(f"{path}: missing key [{table}].{key}")
            v = t[key]
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise CalibrationFileError(
                    f"{path}: [{table}].{key} must be a number{_line(text, table, key)}")
            values[table].append(float(v))
    try:
        return Calibration(tuple(values["gains"]), tuple(values["sigma"]),  # type: ignore[arg-type]
                           dict(data.get("source", {})))
    except CalibrationFileError as err:
        raise CalibrationFileError(f"{path}: {err}") from err


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(float(v)) if isinstance(v, float) else str(v)
    s = str(v).replace("\\", "\\\\").replace('"', '\\"')
    return f'"{s}"'


def write_calibration(path: Path, cal: Calibration, *, overwrite: bool = False,
                      comment: str = "") -> None:
    """Write atomically (temporary file in the same directory, then rename)."""
    path = Path(path)
    if path.exists() and not overwrite:
        from formats.errors import OutputExistsError

        raise OutputExistsError(f"{path}: already exists (use --force to replace it)")
    lines = ["# Strain-gauge calibration written by `shearer calibrate`.",
             "# Gains turn raw strain into net force, Eq. (23) [N per unit strain]."]
    if comment:
        lines += [f"# {c}" for c in comment.splitlines()]
    lines += [f"format_version = {CALIBRATION_FORMAT}", "", "[gains]"]
    lines += [f"{k} = {g!r}" for k, g in zip(GAIN_NAMES, cal.gains, strict=True)]
    lines += ["", "[sigma]"]
    lines += [f"{k} = {s!r}" for k, s in zip(GAIN_NAMES, cal.sigma, strict=True)]
    lines += ["", "[source]"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in cal.source.items()]
    text = "\n".join(lines) + "\n"
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as err:
        from formats.errors import UnwritableOutputError

        raise UnwritableOutputError(f"{path}: cannot write here ({err.strerror})") from err
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
