"""Strain-gauge calibration: the gains K_eps of Eq. (23) from a calibration log."""

from __future__ import annotations

from .calibration_file import Calibration, read_calibration, write_calibration
from .errors import CalibrationError, CalibrationFileError, ManoeuvreMissingError

__all__ = ["Calibration", "CalibrationError", "CalibrationFileError", "ManoeuvreMissingError",
           "read_calibration", "write_calibration"]
