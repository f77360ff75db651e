"""Durations as people type them: ``90s``, ``10min``, ``8h``, ``1.5h`` or plain seconds."""

from __future__ import annotations

import math
import re

from .errors import DurationError

__all__ = ["MAX_DURATION_S", "parse_duration"]

#: Longest simulated time accepted (one day) [s].
MAX_DURATION_S = 86400.0

_UNITS = {"": 1.0, "s": 1.0, "sec": 1.0, "min": 60.0, "m": 60.0, "h": 3600.0, "hr": 3600.0}
_PATTERN = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([a-zA-Z]*)\s*$")


def parse_duration(text: str) -> float:
    """Parse a duration into seconds.

    Accepts a number followed by ``s``, ``min`` (or ``m``), ``h``, or nothing (seconds).

    Raises
    ------
    DurationError
        Malformed text, an unknown unit, a value that is not positive, or longer than
        :data:`MAX_DURATION_S`.
    """
    match = _PATTERN.match(text)
    if match is None:
        raise DurationError(
            f"duration {text!r} is not a number with an optional unit (e.g. 90s, 10min, 8h)"
        )
    value, unit = float(match.group(1)), match.group(2).lower()
    if unit not in _UNITS:
        raise DurationError(f"duration {text!r} has unknown unit {unit!r} (use s, min or h)")
    seconds = value * _UNITS[unit]
    if not math.isfinite(seconds) or seconds <= 0.0:
        raise DurationError(f"duration {text!r} must be positive")
    if seconds > MAX_DURATION_S:
        raise DurationError(f"duration {text!r} exceeds the longest run of 24 h")
    return seconds
