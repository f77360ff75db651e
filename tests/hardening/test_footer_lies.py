"""The data over the footer, at the CLI: a summary pointer into a chunk, a log appended
to another, a chunk repeated -- every intact message is estimated and recovered, and the
warning says nothing was lost (README "Damaged logs and bad input"). Also `shearer
recover` over the MCAP conformance variants: intact files give a complete copy, exit 0.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

import numpy as np
import pytest

from formats import LogReader
from formats import records as rec

from .conftest import Invoke, estimate, same_estimates, warnings
from .logs import S, Span, chunks_of, variant, write

_FOOTER_FROM_END = rec.FOOTER_RECORD_SIZE + 8
_SUITE = Path(os.environ.get(
    "SHEARER_MCAP_CONFORMANCE",
    Path(__file__).resolve().parents[2].parent / "shared" / "mcap-conformance"))


def _count(path: Path) -> int:
    return sum(c.message_count for c in LogReader(path, allow_damaged=True).channels.values())


def test_summary_start_into_a_chunk_loses_nothing(shearer: Invoke, healthy_log: Path,
                                                  tmp_path: Path) -> None:
    data = bytearray(healthy_log.read_bytes())
    offset, _length = chunks_of(healthy_log, "/ins/velocity")[1]
    struct.pack_into("<Q", data, len(data) - _FOOTER_FROM_END + 9, offset + 100)
    bad = tmp_path / "pointer.mcap"
    bad.write_bytes(bytes(data))
    r = estimate(shearer, bad, tmp_path / "est", code=4)
    assert "0 chunk(s) and 0 message(s) lost" in r.output
    same_estimates(tmp_path / "est", _reference(shearer, healthy_log, tmp_path))
    r = shearer("recover", bad, "-o", tmp_path / "copy.mcap", code=4)
    assert "0 message(s) lost" in r.output
    assert _count(tmp_path / "copy.mcap") == _count(healthy_log)


def _reference(shearer: Invoke, log: Path, tmp_path: Path) -> Path:
    estimate(shearer, log, tmp_path / "ref")
    return tmp_path / "ref"


def test_an_appended_log_is_recovered_whole(shearer: Invoke, span: Span, healthy_log: Path,
                                            tmp_path: Path) -> None:
    def later(s: Span) -> None:  # the logger restarted 60 s after the first log began
        for cols in s.values():
            cols["log_time_ns"] = np.asarray(cols["log_time_ns"]) + 60 * S

    second = write(tmp_path / "second.mcap", variant(span, later))
    both = tmp_path / "appended.mcap"
    both.write_bytes(healthy_log.read_bytes() + second.read_bytes())
    r = shearer("recover", both, "-o", tmp_path / "copy.mcap", code=4)
    assert "a second log starts at byte" in r.output and "0 message(s) lost" in r.output
    assert _count(tmp_path / "copy.mcap") == 2 * _count(healthy_log)


def test_a_repeated_chunk_drops_no_valid_sample(shearer: Invoke, healthy_log: Path,
                                                tmp_path: Path) -> None:
    data = healthy_log.read_bytes()
    offset, length = chunks_of(healthy_log, "/ins/velocity")[0]
    mi_end = offset + length + 9 + 6 + 16 * _chunk_count(healthy_log, offset)
    bad = tmp_path / "repeated.mcap"
    bad.write_bytes(data[:mi_end] + data[offset:mi_end] + data[mi_end:])
    r = estimate(shearer, bad, tmp_path / "est", code=4)
    assert "repeated message(s) read once" in r.output
    assert not any("overlap" in w or "backwards" in w for w in warnings(r))
    same_estimates(tmp_path / "est", _reference(shearer, healthy_log, tmp_path))


def _chunk_count(path: Path, offset: int) -> int:
    r = LogReader(path)
    (chunk,) = [c for c in r._index.chunks if c.offset == offset]
    counts = r._index_counts(chunk)
    assert counts is not None
    return int(np.sum(list(counts.values())))


_INTACT = sorted(p for p in _SUITE.glob("*/*.mcap")
                 if "-pad" in p.stem or p.parent.name in ("OneAttachment", "OneMetadata")
                 ) if _SUITE.is_dir() else []


@pytest.mark.skipif(not _INTACT, reason=f"the MCAP conformance suite is not at {_SUITE}")
@pytest.mark.parametrize("path", _INTACT[::4], ids=lambda p: p.stem)
def test_recover_finds_no_damage_in_conformance_files(shearer: Invoke, path: Path,
                                                      tmp_path: Path) -> None:
    r = shearer("recover", path, "-o", tmp_path / "copy.mcap", code=0)
    assert "no damage found; the copy is complete" in r.output
