"""Errors of the physics model package."""

from __future__ import annotations

__all__ = ["ModelError", "ParamsError"]


class ModelError(Exception):
    """Base class of every error raised by :mod:`model`."""


class ParamsError(ModelError, ValueError):
    """A parameter file is missing, malformed, or holds an invalid value.

    The message names the file, the key (``[section].key``) and, where it can be
    found, the line.
    """
