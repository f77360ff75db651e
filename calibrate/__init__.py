"""Strain-gauge calibration: the gains K_eps of Eq. (23) from a calibration log.

:func:`calibrate_log` is the entry point of ``shearer calibrate`` (fit, then write the
TOML); :func:`fit_log` fits without writing. docs/calibration.md has the procedure.
"""

from __future__ import annotations

from .calibration_file import Calibration, read_calibration, write_calibration
from .errors import CalibrationError, CalibrationFileError, ManoeuvreMissingError
from .procedure import CalibrationOptions, CalibrationResult, calibrate_log, fit_log

__all__ = ["Calibration", "CalibrationError", "CalibrationFileError", "CalibrationOptions",
           "CalibrationResult", "ManoeuvreMissingError", "calibrate_log", "fit_log",
           "read_calibration", "write_calibration"]
