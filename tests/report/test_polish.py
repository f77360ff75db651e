"""What a reader should never see: a blank figure, text with holes, routine warnings."""

from __future__ import annotations

import re
import struct
from pathlib import Path

import pytest

from report import ReportOptions, make_report
from report import figures as fg
from report.document import _score_html


def _png_height(png: bytes) -> int:
    return int(struct.unpack(">II", png[16:24])[1])


def test_too_few_steady_revolutions_says_so(plain_estimate: Path, plain_log: Path,
                                            tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    drawn = make_report(plain_estimate, ReportOptions(out_dir=tmp_path / "a", log=plain_log))
    page = (tmp_path / "a" / "report.html").read_text()
    n = int(re.search(r"against drum angle over (\d+) revolutions of steady cutting",
                      page).group(1))  # type: ignore[union-attr]
    assert fg.MIN_ANGLE_REVS <= n <= 40      # the caption counts what the figure draws
    full = _png_height((tmp_path / "a" / "figures" / "angle.png").read_bytes())
    assert not drawn.document["events"]

    monkeypatch.setattr(fg, "MIN_ANGLE_REVS", 10**6)   # no shift has that many
    make_report(plain_estimate, ReportOptions(out_dir=tmp_path / "b", log=plain_log))
    page = (tmp_path / "b" / "report.html").read_text()
    assert f"not drawn, only {n} steady revolutions" in page
    assert "over 40 healthy revolutions" not in page
    # the figure is the one-line notice, not three empty panels
    assert _png_height((tmp_path / "b" / "figures" / "angle.png").read_bytes()) < full / 3


def _score(matched: int) -> dict[str, object]:
    stats = {"median": None, "mean": None, "max": None}
    return {
        "face_frame_offset_m": 100.0,
        "pick_failure": {"true": 0, "detected": 0, "matched": matched, "recall": None,
                         "precision": None, "latency_s": stats, "latency_revolutions": stats,
                         "face_error_m": stats, "angle_error_rad": stats,
                         "pick_index_correct": None if matched == 0 else 1.0},
        "out_of_seam": {"true": 1, "detected": 1, "found": 1, "recall": 1.0,
                        "precision": 1.0, "face_start_error_m": stats,
                        "face_end_error_m": stats,
                        "acceptance_subset": {"true": 1, "found": 1, "recall": 1.0,
                                              "rule": ">= 2.0 m long"}},
    }


def test_score_text_has_no_holes() -> None:
    text = _score_html(_score(0))
    assert "for - of" not in text and "No lost pick to match" in text
    assert "- rev." not in text and "- m" not in text and "(- s)" not in text
    text = _score_html(_score(2))
    assert "Pick index right for 100 % of the 2 matched lost picks" in text
    # a simulated log with no event at all: no frame to compare in, so no sentence on it
    empty = _score(0)
    empty["out_of_seam"]["true"] = 0  # type: ignore[index]
    assert "simulator's frame" not in _score_html(empty)
    assert "simulator's frame" in _score_html(_score(0))


def test_routine_gating_is_one_summary_line() -> None:
    from estimator.pipeline import EstimateResult
    from estimator.timebase import ChannelTimes, TimeAudit
    from shearer_cli.cmd_estimate import ROUTINE_GATED_SHARE, _gated_shares

    times = TimeAudit({t: ChannelTimes(t, samples=6000) for t in ("/haulage", "/cutter")})
    res = EstimateResult(Path("e.parquet"), Path("e.mcap"), 3000, 60.0, 3.0,
                         gated={"/haulage": 10, "/cutter": int(6000 * ROUTINE_GATED_SHARE)},
                         times=times)
    routine, odd = _gated_shares(res)
    assert [t for t, _, _ in routine] == ["/haulage"]
    assert [t for t, _, _ in odd] == ["/cutter"]      # 1 % of its updates: worth a warning
    # without sample counts, every rejection is reported
    routine, odd = _gated_shares(EstimateResult(Path("e"), Path("m"), 1, 1.0, 1.0,
                                                gated={"/haulage": 1}))
    assert not routine and len(odd) == 1
