"""The one place that decides how model functions are compiled.

Every function decorated with :data:`kernel` is plain NumPy on scalars and small
arrays; numba compiles it on first use (cached on disk). ``fn.py_func`` is the
uncompiled NumPy twin, which the tests compare against the compiled kernel.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

from numba import njit

F = TypeVar("F", bound=Callable[..., Any])


def kernel(fn: F) -> F:
    """Compile ``fn`` with numba (nopython, cached, releases the GIL)."""
    return njit(cache=True, nogil=True)(fn)  # type: ignore[return-value]
