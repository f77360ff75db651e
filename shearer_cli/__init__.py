"""The `shearer` command line: a thin adapter that parses, calls the library, prints."""

from __future__ import annotations

__all__ = ["__version__"]

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("shearer")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0+unknown"
