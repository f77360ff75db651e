"""Write a file atomically: a hidden temporary file, renamed into place when complete."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import BinaryIO

from formats.errors import OutputExistsError, UnwritableOutputError

__all__ = ["AtomicOutput"]


def _current_umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


class AtomicOutput:
    """A temporary file next to ``path`` that becomes ``path`` on :meth:`commit`.

    Parameters
    ----------
    path : os.PathLike or str
        The final file.
    overwrite : bool
        Whether an existing ``path`` may be replaced.

    Raises
    ------
    OutputExistsError
        If ``path`` exists and ``overwrite`` is False (checked before anything is
        written, and again, without clobbering, at commit).
    UnwritableOutputError
        If ``path`` is a directory, or its directory is missing or not writable.
    """

    def __init__(self, path: str | os.PathLike[str], *, overwrite: bool) -> None:
        self.path = Path(os.fspath(path))
        self.overwrite = overwrite
        self._done = False
        if self.path.is_dir():
            raise UnwritableOutputError(f"{self.path}: is a directory, expected a file name")
        if not overwrite and (self.path.exists() or self.path.is_symlink()):
            raise OutputExistsError(
                f"{self.path}: already exists; pass overwrite=True to replace it"
            )
        parent = self.path.parent
        if not parent.is_dir():
            raise UnwritableOutputError(f"{self.path}: directory {parent} does not exist")
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".partial", dir=parent)
        except OSError as err:
            raise UnwritableOutputError(
                f"{self.path}: cannot create a file in {parent}: {err.strerror or err}"
            ) from err
        self.tmp = Path(tmp)
        try:
            os.fchmod(fd, 0o666 & ~_current_umask())
            self.file: BinaryIO = os.fdopen(fd, "wb", buffering=1 << 20)
        except OSError as err:
            os.close(fd)
            self.tmp.unlink(missing_ok=True)
            raise UnwritableOutputError(f"{self.path}: cannot open {tmp}: {err}") from err

    def commit(self) -> None:
        """Flush to disk and move the file into place.

        Raises
        ------
        UnwritableOutputError
            If flushing or renaming fails (the temporary file is removed).
        OutputExistsError
            If ``path`` appeared meanwhile and ``overwrite`` is False.
        """
        if self._done:
            return
        try:
            self.file.flush()
            os.fsync(self.file.fileno())
            self.file.close()
            self._move()
        except OutputExistsError:
            self.discard()
            raise
        except OSError as err:
            self.discard()
            raise UnwritableOutputError(f"{self.path}: writing failed: {err}") from err
        self._done = True
        with contextlib.suppress(OSError):
            dir_fd = os.open(self.path.parent, os.O_RDONLY)
            try:
                os.fsync(dir_fd)
            finally:
                os.close(dir_fd)

    def _move(self) -> None:
        if self.overwrite:
            os.replace(self.tmp, self.path)
            return
        try:
            os.link(self.tmp, self.path)  # fails if the target exists: never clobbers
        except FileExistsError as err:
            raise OutputExistsError(f"{self.path}: appeared while it was written; kept it") from err
        except OSError:  # a file system without hard links
            if self.path.exists():
                raise OutputExistsError(
                    f"{self.path}: appeared while it was written; kept it"
                ) from None
            os.replace(self.tmp, self.path)
        else:
            self.tmp.unlink()

    def discard(self) -> None:
        """Close and delete the temporary file; ``path`` is not touched."""
        if self._done:
            return
        self._done = True
        with contextlib.suppress(OSError):
            self.file.close()
        with contextlib.suppress(OSError):
            self.tmp.unlink(missing_ok=True)
