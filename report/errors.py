"""Errors of the report package (exit codes of data.md: 2 usage, 3 bad input).

Each error carries the exit code the CLI maps it to, ``exit_code``; the message names the
file or item, what was expected and what was found.
"""

from __future__ import annotations

__all__ = [
    "EstimateFormatError",
    "NoCuttingError",
    "ReportError",
    "ReportInputError",
    "ReportOutputExistsError",
    "ReportUsageError",
]


class ReportError(Exception):
    """Base of every error raised by :mod:`report`; ``exit_code`` 3 unless stated."""

    exit_code: int = 3


class ReportInputError(ReportError, ValueError):
    """The input is missing, unreadable or not what was expected."""


class EstimateFormatError(ReportInputError):
    """A Parquet file that is not a ``shearer estimate`` output (column or metadata)."""


class NoCuttingError(ReportInputError):
    """The input holds no revolution of either drum while cutting."""


class ReportUsageError(ReportError, ValueError):
    """A bad option value (unknown event kind for ``--fail-on``, ...)."""

    exit_code = 2


class ReportOutputExistsError(ReportError, FileExistsError):
    """An output exists and replacing it was not asked for (``--force``)."""

    exit_code = 2
