"""Errors of the estimator package."""

from __future__ import annotations

__all__ = [
    "DamagedInputError",
    "DivergedError",
    "EstimatorError",
    "InputDataError",
    "MissingChannelError",
    "NotAShearerLogError",
    "TimeOrderError",
]


class EstimatorError(Exception):
    """Base class of every error raised by :mod:`estimator`."""


class InputDataError(EstimatorError, ValueError):
    """The sensor data cannot be used as it is (the message says what and where)."""


class MissingChannelError(InputDataError):
    """A channel the estimator needs is not in the log."""


class NotAShearerLogError(InputDataError):
    """The log holds none of the shearer channels."""


class TimeOrderError(InputDataError):
    """Time goes backwards on a channel."""


class DivergedError(EstimatorError, RuntimeError):
    """The normalised innovations stayed far above their expectation."""


class DamagedInputError(InputDataError):
    """The log is damaged and what is readable of it does not suffice to estimate: a
    channel lost entirely, or too little time left (the CLI exits 4, input damaged)."""
