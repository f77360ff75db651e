"""Blocks of decoded rows: ordering, concatenation into preallocated columns, batching.

Rows are ordered by ``(log time, chunk offset, record offset)`` -- log time first,
file order for equal times -- the same order in which the generic reader yields
messages, so that the columnar and the generic paths agree row for row.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from formats.columnar import Leaf
from formats.columns import Columns

if TYPE_CHECKING:
    from formats.index import ChunkRef

__all__ = ["I64_MAX", "RowBlock", "batches", "clamp64", "fill", "ordered"]

I64_MIN, I64_MAX = -(2**63), 2**63 - 1


def clamp64(value: int) -> int:
    """``value`` limited to the int64 range of the time columns."""
    return min(max(value, I64_MIN), I64_MAX)


@dataclass
class RowBlock:
    """Rows decoded from chunks, with their ordering keys.

    Attributes
    ----------
    times : numpy.ndarray of int64, shape (n,)
        Log times.
    chunk_offsets, offsets : numpy.ndarray of int64, shape (n,)
        File offset of each row's chunk, and the row's record offset in the chunk.
    cols : dict of str to numpy.ndarray
        The columns (possibly strided views into a chunk's buffer).
    """

    times: NDArray[np.int64]
    chunk_offsets: NDArray[np.int64]
    offsets: NDArray[np.int64]
    cols: dict[str, NDArray[Any]]

    @classmethod
    def of_chunk(
        cls,
        times: NDArray[np.int64],
        chunk_offset: int,
        offsets: NDArray[np.int64],
        cols: dict[str, NDArray[Any]],
    ) -> RowBlock:
        """Rows of one chunk."""
        return cls(times, np.full(len(times), chunk_offset, np.int64), offsets, cols)

    def tail(self, start: int) -> RowBlock:
        """Rows ``start:``."""
        return RowBlock(
            self.times[start:],
            self.chunk_offsets[start:],
            self.offsets[start:],
            {k: v[start:] for k, v in self.cols.items()},
        )


def ordered(parts: list[RowBlock], wanted: list[Leaf]) -> RowBlock:
    """Concatenate blocks; sort rows by (log time, chunk offset, record offset).

    The sort is skipped when the rows are in order already (the usual case).
    """
    if not parts:
        empty = np.empty(0, np.int64)
        cols = {leaf.name: np.empty((0, *leaf.shape), leaf.dtype) for leaf in wanted}
        return RowBlock(empty, empty, empty, cols)
    if len(parts) == 1:
        joined = parts[0]
    else:
        joined = RowBlock(
            np.concatenate([p.times for p in parts]),
            np.concatenate([p.chunk_offsets for p in parts]),
            np.concatenate([p.offsets for p in parts]),
            {k: np.concatenate([p.cols[k] for p in parts]) for k in parts[0].cols},
        )
    times, coff, offs = joined.times, joined.chunk_offsets, joined.offsets
    if len(times) > 1:
        dt, dc, do = times[1:] - times[:-1], coff[1:] - coff[:-1], offs[1:] - offs[:-1]
        unordered = (dt < 0) | ((dt == 0) & ((dc < 0) | ((dc == 0) & (do < 0))))
        if unordered.any():
            order = np.lexsort((offs, coff, times))
            joined = RowBlock(
                times[order],
                coff[order],
                offs[order],
                {k: v[order] for k, v in joined.cols.items()},
            )
    return joined


def fill(
    capacity: int, wanted: list[Leaf], parts: Iterator[tuple[ChunkRef, RowBlock | None]]
) -> RowBlock:
    """Copy blocks into preallocated columns (one copy per column), then order them.

    ``capacity`` is the expected number of rows (from the message indexes); the columns
    grow if the blocks hold more (an index that lied).
    """
    times = np.empty(capacity, np.int64)
    coffs = np.empty(capacity, np.int64)
    offs = np.empty(capacity, np.int64)
    cols = {leaf.name: np.empty((capacity, *leaf.shape), leaf.dtype) for leaf in wanted}
    n = 0
    for _chunk, part in parts:
        if part is None or not len(part.times):
            continue
        k = len(part.times)
        if n + k > len(times):
            grow = max(k, len(times)) + k
            times = np.concatenate([times[:n], np.empty(grow, np.int64)])
            coffs = np.concatenate([coffs[:n], np.empty(grow, np.int64)])
            offs = np.concatenate([offs[:n], np.empty(grow, np.int64)])
            cols = {
                name: np.concatenate([c[:n], np.empty((grow, *c.shape[1:]), c.dtype)])
                for name, c in cols.items()
            }
        times[n : n + k] = part.times
        coffs[n : n + k] = part.chunk_offsets
        offs[n : n + k] = part.offsets
        for name, col in cols.items():
            col[n : n + k] = part.cols[name]
        n += k
    joined = RowBlock(times[:n], coffs[:n], offs[:n], {k: v[:n] for k, v in cols.items()})
    return ordered([joined], wanted)


def batches(
    topic: str,
    msgtype: str,
    wanted: list[Leaf],
    parts: Iterator[tuple[ChunkRef, RowBlock | None]],
    *,
    start_ns: int | None,
    batch_ns: int,
) -> Iterator[Columns]:
    """Group rows into time windows ``[t0 + k batch_ns, t0 + (k + 1) batch_ns)``.

    ``parts`` come in chunk start-time order, so when a chunk starting at ``s`` arrives,
    every pending row before ``s`` is final: the windows that end by ``s`` are emitted.
    ``t0`` is ``start_ns``, else the first chunk's start time. Memory holds about one
    chunk and one window.
    """
    pending: list[RowBlock] = []
    t0: int | None = None if start_ns is None else clamp64(start_ns)

    def emit(limit: int | None) -> Iterator[Columns]:
        nonlocal pending
        if not pending or t0 is None:
            return
        rows = ordered(pending, wanted)
        times = rows.times
        if limit is None:
            cut = len(times)
        else:
            boundary = t0 + ((clamp64(limit) - t0) // batch_ns) * batch_ns
            cut = int(np.searchsorted(times, clamp64(boundary), side="left"))
        if cut:
            window = (times[:cut] - t0) // batch_ns
            bounds = [0, *(np.flatnonzero(np.diff(window)) + 1).tolist(), cut]
            for a, b in itertools.pairwise(bounds):
                yield Columns(
                    topic,
                    msgtype,
                    times[a:b],
                    {leaf.name: rows.cols[leaf.name][a:b] for leaf in wanted},
                )
        pending = [rows.tail(cut)] if cut < len(times) else []

    for chunk, part in parts:
        if t0 is None:
            # The first chunk starts earliest. (Clamped: a damaged chunk header may hold
            # any uint64.)
            t0 = clamp64(chunk.start_ns)
        yield from emit(chunk.start_ns)
        if part is not None and len(part.times):
            pending.append(part)
    yield from emit(None)
