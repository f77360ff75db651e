"""What was lost from a damaged log: :class:`DamageReport`."""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["DamageReport"]


@dataclass(frozen=True, slots=True)
class DamageReport:
    """What a damaged log lost, as found by ``LogReader(..., allow_damaged=True)``.

    The unit of integrity is a chunk: a chunk is used only if it is complete and its
    CRC matches; records outside chunks (schemas, channels, metadata) only if complete
    and well formed.

    Attributes
    ----------
    path : str
        The log.
    file_size : int
        Its size in bytes.
    truncated : bool
        True if the file ends early (no footer).
    bytes_lost : int
        Bytes of the file that could not be used (damaged chunks and records, and
        everything after a truncation point). Data that a truncated file never
        received cannot be counted.
    chunks_lost : int
        Chunks skipped (incomplete, failing their CRC, or undecodable).
    messages_lost : int
        Messages in the lost chunks or undecodable -- exact where a message index
        survived, otherwise estimated from the chunk's size.
    messages_lost_exact : bool
        False if ``messages_lost`` holds an estimate.
    messages_duplicated : int
        Messages of chunks that the file holds twice, byte for byte: read once, and not
        lost.
    problems : tuple of str
        One line per problem found, with its byte offset.
    """

    path: str
    file_size: int
    truncated: bool = False
    bytes_lost: int = 0
    chunks_lost: int = 0
    messages_lost: int = 0
    messages_lost_exact: bool = True
    messages_duplicated: int = 0
    problems: tuple[str, ...] = field(default_factory=tuple)

    @property
    def damaged(self) -> bool:
        """True if anything was lost or found wrong."""
        return bool(self.problems)

    def __str__(self) -> str:
        if not self.damaged:
            return f"{self.path}: no damage found"
        approx = "" if self.messages_lost_exact else "about "
        head = (
            f"{self.path}: {'truncated, ' if self.truncated else ''}{self.bytes_lost} of"
            f" {self.file_size} bytes unusable, {self.chunks_lost} chunk(s) and"
            f" {approx}{self.messages_lost} message(s) lost"
        )
        if self.messages_duplicated:
            head += f", {self.messages_duplicated} repeated message(s) read once"
        return "\n".join([head, *("  " + p for p in self.problems)])


class DamageTracker:
    """Mutable accumulator behind :class:`DamageReport` (internal)."""

    def __init__(self, path: str, file_size: int) -> None:
        self.path = path
        self.file_size = file_size
        self.truncated = False
        self.bytes_lost = 0
        self.chunks_lost = 0
        self.messages_lost = 0
        self.exact = True
        self.duplicated = 0
        self.problems: list[str] = []
        self._seen: set[tuple[object, ...]] = set()

    def add(
        self,
        problem: str,
        *,
        key: tuple[object, ...] | None = None,
        bytes_lost: int = 0,
        chunks_lost: int = 0,
        messages_lost: int = 0,
        exact: bool = True,
    ) -> None:
        """Record a problem once (``key`` deduplicates repeated reads of one chunk)."""
        if key is not None:
            if key in self._seen:
                return
            self._seen.add(key)
        self.problems.append(problem)
        self.bytes_lost += bytes_lost
        self.chunks_lost += chunks_lost
        self.messages_lost += messages_lost
        self.exact = self.exact and exact

    def report(self) -> DamageReport | None:
        """A snapshot, or None if nothing was found."""
        if not self.problems:
            return None
        return self.snapshot()

    def snapshot(self) -> DamageReport:
        """A snapshot (also when nothing was found)."""
        return DamageReport(
            path=self.path,
            file_size=self.file_size,
            truncated=self.truncated,
            bytes_lost=self.bytes_lost,
            chunks_lost=self.chunks_lost,
            messages_lost=self.messages_lost,
            messages_lost_exact=self.exact,
            messages_duplicated=self.duplicated,
            problems=tuple(self.problems),
        )
