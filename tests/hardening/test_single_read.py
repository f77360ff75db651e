"""The estimator's one read of a log (``estimator.pipeline.READ_BUDGET``) against its
span-by-span reads of a long log: the same estimates, the same errors and exit codes.

Every log here is short, so ``shearer estimate`` takes the single read; with the budget
at zero it reads span by span, as it does a log of hours.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import estimator.pipeline
import formats.reader
from estimator.pipeline import read_span, required_topics
from estimator.timebase import read_and_audit
from formats import LogReader
from tests.estimator.synthetic import T0_NS

from .conftest import Invoke, estimate, same_estimates, warnings
from .logs import S, Span, chunks_of, select, truncate, variant, write


def _nan(s: Span) -> None:
    s["/strain"]["arm_left_microstrain"][[100, 200, 300]] = np.nan
    s["/haulage"]["force_left_n"][50] = np.inf


def _set_back(s: Span) -> None:
    for cols in s.values():
        t = cols["log_time_ns"]
        cols["log_time_ns"] = np.where(t >= T0_NS + 12 * S, t - 2_345_678_901, t)


def _shuffled_and_repeated(s: Span) -> None:
    rng = np.random.default_rng(3)
    n = len(s["/cutter"]["log_time_ns"])
    select(s["/cutter"], rng.permutation(np.r_[np.arange(n), np.arange(500, 512)]))


def _no_hydraulics(s: Span) -> None:
    del s["/hydraulics"]


def _log(kind: str, span: Span, tmp_path: Path) -> Path:
    edits: dict[str, Callable[[Span], None]] = {
        "nan": _nan, "set-back": _set_back, "shuffled": _shuffled_and_repeated,
        "missing": _no_hydraulics}
    if kind in edits:
        return write(tmp_path / "log.mcap", variant(span, edits[kind]))
    log = write(tmp_path / "log.mcap", span, chunk_size=8 * 1024)
    if kind == "truncated":
        return truncate(log, tmp_path / "cut.mcap", int(log.stat().st_size * 0.8))
    if kind == "corrupt":
        data = bytearray(log.read_bytes())
        offset, length = chunks_of(log, "/strain")[3]
        data[offset + length - 20] ^= 0xFF
        (tmp_path / "bad.mcap").write_bytes(bytes(data))
        return tmp_path / "bad.mcap"
    return log


@pytest.mark.parametrize(("kind", "code"), [
    ("healthy", 0), ("nan", 0), ("set-back", 4), ("shuffled", 0), ("missing", 3),
    ("truncated", 4), ("corrupt", 4)])
def test_one_read_and_span_reads_agree(shearer: Invoke, span: Span, tmp_path: Path,
                                       monkeypatch: pytest.MonkeyPatch, kind: str,
                                       code: int) -> None:
    log = _log(kind, span, tmp_path)
    args = () if kind == "healthy" else ("--no-smoother",)  # the smoother once: time
    a, b = tmp_path / "out-a" / "est", tmp_path / "out-b" / "est"
    a.parent.mkdir()
    b.parent.mkdir()  # estimate creates no directory (a missing one is refused)
    one = estimate(shearer, log, a, code=code, args=args)
    monkeypatch.setattr(estimator.pipeline, "READ_BUDGET", 0)
    spans = estimate(shearer, log, b, code=code, args=args)
    assert one.output.replace(str(a), str(b)) == spans.output
    if code != 3:
        same_estimates(a, b)
    if kind != "healthy":
        assert warnings(one) or code == 3


def test_slices_of_the_one_read_are_the_span_reads(span: Span, tmp_path: Path) -> None:
    """Any window of the channels read whole equals reading that window: the same rows
    in the same order (equal times in file order, out-of-order writes sorted)."""
    log = write(tmp_path / "log.mcap", variant(span, _shuffled_and_repeated),
                chunk_size=8 * 1024)
    reader = LogReader(log)
    fields = estimator.pipeline._fields_by_topic()
    times, data = read_and_audit(reader, fields)
    rng = np.random.default_rng(5)
    t0, t1 = reader.time_range
    windows: list[tuple[int | None, int | None]] = [(None, None), (t0, t1 + 1), (0, 0)]
    windows += [tuple(sorted(rng.integers(t0 - S, t1 + S, 2))) for _ in range(20)]
    for a, b in windows:
        want = read_span(reader, a, b, times)
        got = estimator.pipeline._slice_span(reader.path, data, a, b, times)
        assert list(got) == list(want)
        for topic in want:
            assert list(got[topic]) == list(want[topic])
            for f, v in want[topic].items():
                np.testing.assert_array_equal(got[topic][f], v, err_msg=f"{topic} {f}")


def test_each_chunk_is_decompressed_once(span: Span, tmp_path: Path,
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    log = write(tmp_path / "log.mcap", span, chunk_size=8 * 1024)
    loads: Counter[int] = Counter()
    load = formats.reader.load_chunk

    def counted(f: Any, chunk: Any, index: Any) -> bytes:
        loads[chunk.offset] += 1
        return load(f, chunk, index)

    monkeypatch.setattr(formats.reader, "load_chunk", counted)
    from model.params import load_params

    for smoother in (False, True):
        loads.clear()
        estimator.pipeline.estimate_log(
            log, tmp_path / "est", load_params(),
            estimator.pipeline.EstimateOptions(smoother=smoother, chunk_s=5.0),
            overwrite=True)
        needed = {o for t in required_topics() for o, _ in chunks_of(log, t)}
        assert set(loads) == needed
        assert max(loads.values()) == 1
