"""Errors raised by :mod:`sim`.

Every error derives from :class:`SimError`, mixed with the built-in exception that fits.
The CLI maps them to exit codes: :class:`ScenarioError` and :class:`DurationError` are
usage errors (exit 2).
"""

from __future__ import annotations

__all__ = ["DurationError", "ScenarioError", "SimError"]


class SimError(Exception):
    """Base of every error raised by :mod:`sim`."""


class ScenarioError(SimError, ValueError):
    """An unknown scenario name, or a scenario definition that cannot be run."""


class DurationError(SimError, ValueError):
    """A duration that is malformed, not positive, or too long."""
