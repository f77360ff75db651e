"""Errors of the calibration package."""

from __future__ import annotations

__all__ = ["CalibrationError", "CalibrationFileError", "ManoeuvreMissingError"]


class CalibrationError(Exception):
    """Base class of every error raised by :mod:`calibrate` (exit code 3)."""

    exit_code = 3


class CalibrationFileError(CalibrationError, ValueError):
    """A calibration file is missing, malformed or incomplete (names key and line)."""


class ManoeuvreMissingError(CalibrationError, ValueError):
    """The log lacks a manoeuvre the calibration procedure needs (names which)."""
