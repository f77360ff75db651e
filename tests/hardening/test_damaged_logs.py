"""Damaged and wrong input files: estimate what is readable, refuse clearly, never crash.

README "Damaged logs and bad input": truncated (exit 4), corrupt chunk (4), summary or
index missing (0) or damaged (4), empty / not MCAP / a directory / missing (3); and
`shearer recover` (4 when something was lost, the copy then estimates cleanly).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from formats import LogReader

from .conftest import Invoke, error_line, estimate, same_estimates, warnings
from .logs import Span, chunks_of, corrupt, rewrite, truncate, write

#: Small chunks: every channel spans several, so a cut keeps part of each.
SMALL_CHUNKS = 8 * 1024


@pytest.fixture(scope="module")
def small_chunks(span: Span, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write(tmp_path_factory.mktemp("small") / "small.mcap", span, chunk_size=SMALL_CHUNKS)


def _steps(prefix: Path) -> np.ndarray:
    return pq.read_table(f"{prefix}.parquet", columns=["log_time_ns"]).column(0).to_numpy()


def _untouched(path: Path, before: bytes, mtime: int) -> None:
    assert path.read_bytes() == before
    assert path.stat().st_mtime_ns == mtime


@pytest.mark.parametrize("fraction", [0.45, 0.8, 0.97])
def test_truncated_log_estimates_the_readable_part(shearer: Invoke, small_chunks: Path,
                                                   tmp_path: Path, fraction: float) -> None:
    cut = truncate(small_chunks, tmp_path / "cut.mcap",
                   int(small_chunks.stat().st_size * fraction))
    before, mtime = cut.read_bytes(), cut.stat().st_mtime_ns
    r = estimate(shearer, cut, tmp_path / "est", code=4)
    head = next(w for w in warnings(r) if ": truncated, " in w)
    assert "bytes unusable" in head and "estimated the readable part" in head
    assert "shearer recover" in head
    full = LogReader(small_chunks).time_range
    t = _steps(tmp_path / "est")
    assert 0 < t[-1] - t[0] < full[1] - full[0]      # a part, not all
    assert (tmp_path / "est.mcap").exists()
    _untouched(cut, before, mtime)


def test_truncated_summary_loses_nothing_but_says_so(shearer: Invoke, small_chunks: Path,
                                                     tmp_path: Path) -> None:
    cut = truncate(small_chunks, tmp_path / "cut.mcap", small_chunks.stat().st_size - 1)
    r = estimate(shearer, cut, tmp_path / "est", code=4)
    assert "0 chunk(s) and 0 message(s) lost" in r.output
    assert "every data record is intact" in r.output
    estimate(shearer, small_chunks, tmp_path / "ref")
    np.testing.assert_array_equal(_steps(tmp_path / "est"), _steps(tmp_path / "ref"))


def test_truncated_before_a_channel_was_written_names_it(shearer: Invoke, healthy_log: Path,
                                                         tmp_path: Path) -> None:
    # 64 KiB chunks: the slow channels' only chunk is written at the end
    cut = truncate(healthy_log, tmp_path / "cut.mcap", int(healthy_log.stat().st_size * 0.9))
    r = estimate(shearer, cut, tmp_path / "est", code=4)
    assert "channel /inclinometer has no readable messages" in error_line(r)
    assert "the log is damaged" in error_line(r)
    assert not list(tmp_path.glob("est*"))


@pytest.mark.parametrize("size", [0, 5, 12])
def test_cut_in_the_magic_or_header(shearer: Invoke, healthy_log: Path, tmp_path: Path,
                                    size: int) -> None:
    cut = truncate(healthy_log, tmp_path / "cut.mcap", size)
    r = estimate(shearer, cut, tmp_path / "est", code=3 if size == 0 else 4)
    assert ("is empty" if size == 0 else "none of the shearer channels is readable") in \
        error_line(r)


@pytest.mark.parametrize(("compression", "problem"), [
    ("zstd", "does not decompress"), ("none", "CRC")])
def test_corrupt_chunk_is_a_dropout_of_its_channel(shearer: Invoke, span: Span,
                                                   tmp_path: Path, compression: str,
                                                   problem: str) -> None:
    log = write(tmp_path / "log.mcap", span, compression=compression)
    chunks = chunks_of(log, "/strain")                   # 64 KiB: some 2-4 s of strain each
    offset, length = chunks[len(chunks) // 2]
    bad = corrupt(log, tmp_path / "crc.mcap", offset + length - 20)
    r = estimate(shearer, bad, tmp_path / "est", code=4)
    out = r.output
    assert "1 chunk(s)" in out and f"chunk at byte {offset}" in out and problem in out
    assert any("/strain: no data for" in w and "dropout" in w for w in warnings(r))
    meta = pq.read_schema(tmp_path / "est.parquet").metadata
    assert b"/strain" in meta[b"dropouts"] and meta[b"damaged"]


def test_every_chunk_of_a_channel_corrupt(shearer: Invoke, small_chunks: Path,
                                          tmp_path: Path) -> None:
    data = bytearray(small_chunks.read_bytes())
    for offset, length in chunks_of(small_chunks, "/inclinometer"):
        data[offset + length - 20] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    r = estimate(shearer, bad, tmp_path / "est", code=4)
    assert "channel /inclinometer: none of its" in error_line(r)
    assert not list(tmp_path.glob("est*"))


@pytest.mark.parametrize(("summary", "indexes"), [(False, False), (True, False)])
def test_missing_summary_or_index_is_rebuilt(shearer: Invoke, healthy_log: Path,
                                             healthy_estimate: Path, tmp_path: Path,
                                             summary: bool, indexes: bool) -> None:
    other = rewrite(healthy_log, tmp_path / "other.mcap", summary=summary, indexes=indexes)
    r = estimate(shearer, other, tmp_path / "est", code=0)
    assert not [w for w in warnings(r) if "damaged" in w or ": truncated, " in w]
    same_estimates(tmp_path / "est", healthy_estimate)


def test_corrupt_summary_is_rebuilt_by_scanning(shearer: Invoke, healthy_log: Path,
                                                tmp_path: Path) -> None:
    data = healthy_log.read_bytes()
    footer = len(data) - 8 - 29
    summary_start = int.from_bytes(data[footer + 9: footer + 17], "little")
    bad = corrupt(healthy_log, tmp_path / "bad.mcap", summary_start + 30)
    r = estimate(shearer, bad, tmp_path / "est", code=4)
    assert "summary CRC" in r.output and "0 message(s) lost" in r.output
    assert (tmp_path / "est.parquet").exists()


def test_not_a_log(shearer: Invoke, tmp_path: Path) -> None:
    text = tmp_path / "notes.mcap"
    text.write_text("shift notes: picks replaced on the left drum\n")
    assert "not an MCAP file" in error_line(estimate(shearer, text, tmp_path / "e", code=3))
    folder = tmp_path / "folder.mcap"
    folder.mkdir()
    assert "is a directory" in error_line(estimate(shearer, folder, tmp_path / "e", code=3))
    missing = tmp_path / "missing.mcap"
    assert "no such file" in error_line(estimate(shearer, missing, tmp_path / "e", code=3))
    assert not list(tmp_path.glob("e.*"))


def test_recover_then_estimate(shearer: Invoke, small_chunks: Path, tmp_path: Path) -> None:
    cut = truncate(small_chunks, tmp_path / "cut.mcap", int(small_chunks.stat().st_size * 0.7))
    before, mtime = cut.read_bytes(), cut.stat().st_mtime_ns
    r = shearer("recover", cut, "-o", tmp_path / "fixed.mcap", code=4)
    assert "wrote" in r.output and "truncated" in r.output and "the copy holds the rest" in \
        r.output
    _untouched(cut, before, mtime)
    fixed = LogReader(tmp_path / "fixed.mcap")            # strict: a complete, valid log
    assert fixed.damage is None and fixed.verify() is None
    r = estimate(shearer, tmp_path / "fixed.mcap", tmp_path / "est", code=0)
    assert not [w for w in warnings(r) if "damaged" in w or ": truncated, " in w]
    # the same readable part as the damaged log gives
    estimate(shearer, cut, tmp_path / "direct", code=4)
    np.testing.assert_array_equal(_steps(tmp_path / "est"), _steps(tmp_path / "direct"))


def test_recover_intact_and_refusals(shearer: Invoke, healthy_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "copy.mcap"
    assert "no damage found" in shearer("recover", healthy_log, "-o", out, code=0).output
    r = shearer("recover", healthy_log, "-o", out, code=2)
    assert "already exists (use --force to replace it)" in error_line(r)
    shearer("recover", healthy_log, "-o", out, "--force", code=0)
    assert "is the input log" in error_line(
        shearer("recover", out, "-o", out, "--force", code=2))
    assert "does not exist" in error_line(
        shearer("recover", healthy_log, "-o", tmp_path / "no" / "x.mcap", code=2))
    text = tmp_path / "notes.mcap"
    text.write_text("not a log")
    assert "not an MCAP file" in error_line(
        shearer("recover", text, "-o", tmp_path / "y.mcap", code=3))
    assert not (tmp_path / "y.mcap").exists()
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".partial")]
