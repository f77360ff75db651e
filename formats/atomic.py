"""Write a file atomically: a hidden temporary file, renamed into place when complete.

Also the checks every writing command makes before any work (:func:`check_paths`: no
output is one of the inputs, every input is a regular file, every output's directory
exists), a pair of outputs replaced together or not at all (:func:`commit_together`),
and the removal of every temporary file still open when the process is stopped by a
signal (:func:`discard_pending`).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import stat
import tempfile
import threading
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import BinaryIO

from formats.errors import (
    InputNotAFileError,
    OutputExistsError,
    OutputIsInputError,
    UnwritableOutputError,
)

__all__ = [
    "AtomicOutput",
    "check_input_file",
    "check_paths",
    "commit_together",
    "discard_pending",
    "log_fingerprint",
    "printable_path",
    "remove_directories_if_empty",
    "same_file",
    "scratch_directory",
    "track_directory",
]

#: Temporary files not yet committed or discarded, and directories a command created
#: (removed by :func:`discard_pending` when a signal stops the process).
_PENDING: set[Path] = set()
_CREATED_DIRS: list[Path] = []
_SCRATCH: set[Path] = set()
_LOCK = threading.Lock()
#: The signals whose delivery waits while a pair of outputs is renamed into place.
_DEFERRED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def _current_umask() -> int:
    """The process's umask: read from /proc where Linux shows it (setting it to read it
    back, the fallback, briefly changes it for every thread)."""
    with contextlib.suppress(OSError, ValueError), \
            open("/proc/self/status", encoding="ascii", errors="replace") as f:
        for line in f:
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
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
        with _LOCK:
            _PENDING.add(self.tmp)
        try:
            os.fchmod(fd, 0o666 & ~_current_umask())
            self.file: BinaryIO = os.fdopen(fd, "wb", buffering=1 << 20)
        except OSError as err:
            os.close(fd)
            self._forget()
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
        self.finish()
        try:
            self._move()
        except OutputExistsError:
            self.discard()
            raise
        except OSError as err:
            self.discard()
            raise UnwritableOutputError(f"{self.path}: writing failed: {err}") from err
        self._done = True
        self._forget()
        _sync_directory(self.path.parent)

    def finish(self) -> None:
        """Flush the temporary file to disk and close it (``path`` is not touched yet).

        Raises
        ------
        UnwritableOutputError
            If flushing fails (the temporary file is removed).
        """
        if self._done or self.file.closed:
            return
        try:
            self.file.flush()
            os.fsync(self.file.fileno())
            self.file.close()
        except OSError as err:
            self.discard()
            raise UnwritableOutputError(f"{self.path}: writing failed: {err}") from err

    def _forget(self) -> None:
        with _LOCK:
            _PENDING.discard(self.tmp)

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
        self._forget()


def write_atomic(path: str | os.PathLike[str], data: bytes, *, overwrite: bool = True) -> None:
    """Write ``data`` to ``path`` through an :class:`AtomicOutput`: whole or not at all."""
    out = AtomicOutput(Path(path), overwrite=overwrite)
    try:
        out.file.write(data)
        out.commit()
    except BaseException:
        out.discard()
        raise


def _sync_directory(directory: Path) -> None:
    with contextlib.suppress(OSError):
        dir_fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)


@contextlib.contextmanager
def _signals_deferred() -> Iterator[None]:
    """Hold SIGINT, SIGTERM and SIGHUP back until the block is done, then deliver them.

    Python runs signal handlers in the main thread only, so replacing the handlers there
    defers them whatever thread the operating system delivers the signal to. Outside
    the main thread nothing is deferred.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = {s: signal.getsignal(s) for s in _DEFERRED}
    for s in _DEFERRED:
        signal.signal(s, lambda signum, _frame: caught.append(signum))
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        for signum in dict.fromkeys(caught):
            signal.raise_signal(signum)


def commit_together(outputs: Sequence[AtomicOutput]) -> None:
    """Move several outputs into place together, or none of them.

    Every temporary file is flushed to disk first (a full disk fails here, before any
    output is replaced). Then each existing target is kept under a hidden hard link,
    the temporaries are renamed into place with SIGINT, SIGTERM and SIGHUP held back,
    and if a rename fails the targets already replaced get their old files back.

    Raises
    ------
    UnwritableOutputError, OutputExistsError
        As :meth:`AtomicOutput.commit`; every temporary file is removed and every
        target holds what it held before.
    """
    try:
        for out in outputs:
            out.finish()
    except BaseException:
        for out in outputs:
            out.discard()
        raise
    backups: list[tuple[AtomicOutput, Path | None]] = []
    with _signals_deferred():
        try:
            for out in outputs:
                backups.append((out, _backup(out.path) if out.overwrite else None))
            moved: list[tuple[AtomicOutput, Path | None]] = []
            try:
                for out, backup in backups:
                    out._move()
                    moved.append((out, backup))
            except BaseException as err:
                for out, backup in moved:  # put the old pair back
                    with contextlib.suppress(OSError):
                        if backup is not None:
                            os.replace(backup, out.path)
                        else:
                            out.path.unlink()
                for out in outputs:
                    out.discard()
                if isinstance(err, OSError) and not isinstance(err, OutputExistsError):
                    raise UnwritableOutputError(
                        f"{err.filename or outputs[0].path}: writing failed: "
                        f"{err.strerror or err}; the previous outputs are kept") from err
                raise
        finally:
            for _out, backup in backups:
                if backup is not None:
                    with contextlib.suppress(OSError):
                        backup.unlink(missing_ok=True)
    for out in outputs:
        out._done = True
        out._forget()
    for directory in dict.fromkeys(out.path.parent for out in outputs):
        _sync_directory(directory)


def _backup(path: Path) -> Path | None:
    """A hidden hard link to ``path`` in its directory (None: no file, or no hard links)."""
    if not path.is_file() or path.is_symlink():
        return None
    for n in range(100):
        backup = path.with_name(f".{path.name}.{os.getpid()}.{n}.previous")
        try:
            os.link(path, backup)
        except FileExistsError:
            continue
        except OSError:
            return None
        return backup
    return None


def track_directory(path: Path) -> None:
    """Record a directory the command created, for :func:`discard_pending`."""
    with _LOCK:
        _CREATED_DIRS.append(Path(path))


def remove_directories_if_empty(paths: Iterable[Path]) -> None:
    """Remove each of ``paths`` that is an empty directory (the deepest first)."""
    for d in sorted({Path(p) for p in paths}, key=lambda p: len(p.parts), reverse=True):
        with contextlib.suppress(OSError):
            d.rmdir()


def discard_pending() -> None:
    """Delete every temporary file not yet committed, the empty directories the command
    created and its scratch directories: what a signal handler calls before the process
    exits."""
    with _LOCK:
        pending, dirs = list(_PENDING), list(_CREATED_DIRS)
        _PENDING.clear()
        _CREATED_DIRS.clear()
        scratch = list(_SCRATCH)
        _SCRATCH.clear()
    for tmp in pending:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
    remove_directories_if_empty(dirs)
    for d in scratch:
        shutil.rmtree(d, ignore_errors=True)


@contextlib.contextmanager
def scratch_directory(prefix: str) -> Iterator[str]:
    """A temporary directory (``tempfile.TemporaryDirectory``) that
    :func:`discard_pending` also removes, with everything in it."""
    with tempfile.TemporaryDirectory(prefix=prefix) as tmp:
        with _LOCK:
            _SCRATCH.add(Path(tmp))
        try:
            yield tmp
        finally:
            with _LOCK:
                _SCRATCH.discard(Path(tmp))


# --- checks before any work --------------------------------------------------------------


def same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """Whether ``a`` and ``b`` name one file: the same path, a symbolic link to it (either
    way), or a hard link (same device and inode). False if either does not exist."""
    try:
        return os.path.samefile(a, b)
    except (OSError, ValueError):
        return False


def check_input_file(path: str | os.PathLike[str], what: str = "input") -> None:
    """Refuse an existing input that is not a regular file (a FIFO, ``/dev/zero``, a
    socket) before anything opens it: reading one blocks or never ends.

    A missing file or a directory is left to the reader, which says so in its words.

    Raises
    ------
    InputNotAFileError
    """
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):
        return
    if stat.S_ISREG(mode) or stat.S_ISDIR(mode):
        return
    kind = ("a FIFO" if stat.S_ISFIFO(mode) else "a character device" if stat.S_ISCHR(mode)
            else "a block device" if stat.S_ISBLK(mode) else "a socket"
            if stat.S_ISSOCK(mode) else "not a regular file")
    raise InputNotAFileError(f"{os.fsdecode(path)}: {what} is {kind}, expected a regular file")


def check_paths(inputs: Iterable[tuple[str, str | os.PathLike[str] | None]],
                outputs: Iterable[str | os.PathLike[str]]) -> None:
    """The checks a command makes before any work.

    Parameters
    ----------
    inputs : iterable of (what, path or None)
        The files the command reads, each with what it is ("log", "parameter file");
        None entries are skipped.
    outputs : iterable of paths
        Every file the command writes or replaces.

    Raises
    ------
    InputNotAFileError
        An input is a FIFO, a device or a socket (exit 3).
    OutputIsInputError
        An output is one of the inputs: the same path, a symbolic or a hard link to it,
        refused even when outputs may be replaced (exit 2).
    UnwritableOutputError
        An output has no file name, is a directory, or its directory does not exist
        (exit 2; nothing is created).
    """
    given = [(what, Path(os.fspath(p))) for what, p in inputs if p is not None]
    for what, path in given:
        check_input_file(path, what)
    for raw in outputs:
        out = Path(os.fspath(raw))
        if str(raw) == "" or out.name in ("", ".", ".."):
            raise UnwritableOutputError(f"{os.fsdecode(raw)!r}: is not a file name")
        for what, path in given:
            if same_file(out, path):
                raise OutputIsInputError(f"{out}: is the input {what} ({path}); choose "
                                         "another output (refused also with --force)")
        if out.is_dir():
            raise UnwritableOutputError(f"{out}: is a directory, expected a file name")
        if not out.parent.is_dir():
            raise UnwritableOutputError(f"{out}: directory {out.parent} does not exist")


#: Bytes hashed at each end of a file by :func:`log_fingerprint`: enough to tell logs
#: apart (the header, the first chunks, the summary and footer), cheap on an 8-hour log.
FINGERPRINT_SPAN = 1 << 20


def log_fingerprint(path: str | os.PathLike[str]) -> str:
    """A content fingerprint of a file: its size and a SHA-256 of its first and last MiB.

    Written into an estimate's metadata (``source_log_fingerprint``) so that a report
    can tell whether the log it is given is the one the estimate came from. Returns ""
    when the file cannot be read.
    """
    import hashlib

    try:
        with open(path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            h = hashlib.sha256(f.read(FINGERPRINT_SPAN))
            if size > FINGERPRINT_SPAN:
                f.seek(max(FINGERPRINT_SPAN, size - FINGERPRINT_SPAN))
                h.update(f.read(FINGERPRINT_SPAN))
    except OSError:
        return ""
    return f"{size}:{h.hexdigest()[:32]}"


def printable_path(path: str | os.PathLike[str]) -> str:
    """``path`` as valid Unicode text, for metadata and messages: bytes of a file name
    that are not UTF-8 (kept by Python as lone surrogates, which no UTF-8 text can
    hold) become U+FFFD."""
    raw = os.fsencode(path)
    return raw.decode("utf-8", errors="replace")
