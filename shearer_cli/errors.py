"""Exit codes of the `shearer` command (shared/design/data.md), in one place."""

from __future__ import annotations

from enum import IntEnum

__all__ = ["ExitCode"]


class ExitCode(IntEnum):
    OK = 0
    FOUND = 1          # the command found what it was asked to fail on (report --fail-on)
    USAGE = 2          # usage error (bad option value, unknown scenario, output exists)
    BAD_INPUT = 3      # input missing, unreadable or not what was expected
    DAMAGED = 4        # input damaged: data lost, the readable part was processed
    DIVERGED = 5       # the estimator diverged
