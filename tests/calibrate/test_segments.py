"""Segment detection helpers on small arrays with known answers."""

from __future__ import annotations

import numpy as np

from calibrate.segments import Segment, distinct_levels, runs, window_means


def test_runs() -> None:
    m = np.array([0, 1, 1, 0, 0, 1, 0, 1, 1, 1], dtype=bool)
    assert runs(m) == [(1, 3), (5, 6), (7, 10)]
    assert runs(np.zeros(4, dtype=bool)) == []
    assert runs(np.ones(3, dtype=bool)) == [(0, 3)]


def test_window_means_skip_non_finite_and_empty_windows() -> None:
    t = np.array([0, 1, 2, 5, 6, 12], dtype=np.int64)
    x = np.array([1.0, 3.0, np.nan, 4.0, 6.0, 9.0])
    means, counts = window_means(t, x, 0, 5, 3)
    np.testing.assert_array_equal(counts, [2, 2, 1])
    np.testing.assert_allclose(means, [2.0, 5.0, 9.0], rtol=0, atol=0)
    means, counts = window_means(t, x, 0, 5, 4)
    assert counts[3] == 0 and np.isnan(means[3])


def test_distinct_levels_merge_close_ones_and_skip_rejected() -> None:
    def lv(level: float, used: bool = True) -> Segment:
        return Segment("level", 0, 1, used, level_n=level)

    levels = [lv(0.0), lv(80e3), lv(1e3), lv(-80e3), lv(40e3, used=False)]
    assert distinct_levels(levels) == [-80e3, 0.0, 80e3]


def test_segment_as_dict_is_relative_to_the_log_start() -> None:
    s = Segment("level", 3_500_000_000, 9_000_000_000, False, "held for less than 4 s",
                level_n=-80_012.0, direction=1)
    d = s.as_dict(1_000_000_000)
    assert d == {"kind": "level", "start_s": 2.5, "end_s": 8.0, "used": False,
                 "level_kn": -80.012, "direction": 1, "note": "held for less than 4 s"}
    assert s.duration_s == 5.5
