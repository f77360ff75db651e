"""The calibration file: a small, human-readable TOML with the fitted strain gains."""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import CalibrationFileError

__all__ = ["CALIBRATION_FORMAT", "Calibration", "read_calibration", "write_calibration"]

CALIBRATION_FORMAT = 1
GAIN_NAMES = ("K_eps_c", "K_eps_l", "K_eps_r")
#: Largest factor between a calibrated strain gain and its nominal value ([strain] of
#: the parameter file). A bridge's gain departs from nominal by its gauge factor, its
#: bonding and the section it sits on: tens of per cent (the simulator draws up to
#: [faults].strain_gain_max, 15 %). Every unit error is a factor of 1e3 (mV/V for V/V)
#: or 1e6 (strain for microstrain) and falls far outside; a gain a few times off is
#: within, and left to the estimator's divergence test, which flags a calibration 3
#: times off (docs/hardening.md, "Divergence").
GAIN_FACTOR_MAX = 5.0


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


def read_calibration(path: Path, nominal: tuple[float, float, float] | None = None
                     ) -> Calibration:
    """Read a calibration file; a missing table or key names it (and the line).

    With ``nominal`` (the parameter file's ``[strain]`` gains), a gain more than
    :data:`GAIN_FACTOR_MAX` from its nominal value is refused.
    """
    from model.params import read_settings_file

    text = read_settings_file(Path(path), "calibration file", CalibrationFileError)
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
        cal = Calibration(tuple(values["gains"]), tuple(values["sigma"]),  # type: ignore[arg-type]
                          dict(data.get("source", {})))
    except CalibrationFileError as err:
        raise CalibrationFileError(f"{path}: {err}") from err
    if nominal is not None:
        bad = gain_out_of_range(cal.gains, nominal)
        if bad:
            raise CalibrationFileError(f"{path}: [gains].{bad}"
                                       f"{_line(text, 'gains', bad.split(' ', 1)[0])}")
    return cal


def gain_out_of_range(gains: tuple[float, ...], nominal: tuple[float, ...]) -> str:
    """The first gain more than :data:`GAIN_FACTOR_MAX` from its nominal value, described
    (``"K_eps_l = ... is more than a factor of 5 ..."``); "" if every gain is in range."""
    for name, g, g0 in zip(GAIN_NAMES, gains, nominal, strict=True):
        if not g0 / GAIN_FACTOR_MAX <= g <= g0 * GAIN_FACTOR_MAX:
            return (f"{name} = {g:.6g} is more than a factor of {GAIN_FACTOR_MAX:g} from its "
                    f"nominal {g0:.6g} N per unit strain (a unit error or another machine's "
                    "calibration)")
    return ""


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(float(v)) if isinstance(v, float) else str(v)
    # a file name's bytes that are not UTF-8 (lone surrogates in a str) become U+FFFD
    text = str(v).encode("utf-8", "surrogateescape").decode("utf-8", "replace")
    s = text.replace("\\", "\\\\").replace('"', '\\"')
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
    from formats.atomic import AtomicOutput

    # the user's umask applies (AtomicOutput), as for every other output
    out = AtomicOutput(path, overwrite=overwrite)
    try:
        out.file.write(text.encode("utf-8"))
        out.commit()
    except BaseException:
        out.discard()
        raise
