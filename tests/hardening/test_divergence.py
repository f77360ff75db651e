"""Estimator divergence: sustained time-average NIS far above 1 is reported, exit 5 with
the outputs written and flagged; healthy transients (start-up, haulage stops) are not."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from estimator import consistency
from estimator.consistency import RATIO_LIMIT, SUSTAIN_S, WINDOW_S, diverged_windows
from estimator.errors import DivergedError
from model.params import ShearerParams

from .conftest import Invoke, error_line, estimate, warnings

ROWS = 4700.0          # measurement rows in a 5 s window at 50 steps/s
NEED = round(SUSTAIN_S / WINDOW_S)


def _windows(ratios: list[tuple[float, int]], seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Per-window sums for stretches of ``(ratio, windows)``, with 10 % scatter."""
    rng = np.random.default_rng(seed)
    r = np.concatenate([np.full(n, v) for v, n in ratios]) * rng.uniform(0.9, 1.1, sum(
        n for _, n in ratios))
    rows = np.full(r.size, ROWS)
    return r * rows, rows


def test_healthy_transients_are_not_divergence() -> None:
    # drum start-up (7 for 10 s), then cutting at 0.7 with haulage stops: up to 50 for
    # 150 s (the longest measured on simulated shifts), and one of 250 s
    pattern = [(7.0, 2), (0.7, 100)]
    for stop in (30, 30, 50):
        pattern += [(50.0, stop // 2), (8.0, stop // 2), (0.7, 150)]
    nis, rows = _windows(pattern)
    assert diverged_windows(nis, rows) == []


def test_sustained_inconsistency_is_divergence() -> None:
    nis, rows = _windows([(0.7, 40), (7.5, NEED + 20), (0.7, 40)])
    ((a, b, mean, peak),) = diverged_windows(nis, rows)
    assert (a, b) == (40, 40 + NEED + 19)
    assert mean == pytest.approx(7.5, rel=0.05) and peak <= 7.5 * 1.1


def test_divergence_survives_occasional_low_windows_and_gaps() -> None:
    nis, rows = _windows([(7.5, NEED + 20)])
    nis[::15] = 0.5 * ROWS                 # one window in 15 looks healthy
    rows[30:40] = 0.0                      # a dropout of every channel: no information
    nis[30:40] = 0.0
    ((a, b, _, _),) = diverged_windows(nis, rows)
    assert a == 1 and b == NEED + 19       # window 0 is one of the healthy-looking ones


def test_short_logs_and_moderate_excess_are_not_tested() -> None:
    nis, rows = _windows([(10.0, NEED - 1)])
    assert diverged_windows(nis, rows) == []
    nis, rows = _windows([(0.8 * RATIO_LIMIT, 3 * NEED)])
    assert diverged_windows(nis, rows) == []


def _bad_calibration(path: Path, params: ShearerParams, factor: float) -> Path:
    g = params.strain.as_array() * factor
    path.write_text("format_version = 1\n[gains]\n"
                    + "".join(f"{k} = {v!r}\n" for k, v in zip(
                        ("K_eps_c", "K_eps_l", "K_eps_r"), g.tolist(), strict=True))
                    + "[sigma]\nK_eps_c = 0.0\nK_eps_l = 0.0\nK_eps_r = 0.0\n")
    return path


def test_diverged_estimate_exits_5_with_outputs_flagged(shearer: Invoke, healthy_log: Path,
                                                        params: ShearerParams, tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    # The 20 s log is shorter than the 5 min the test needs: shorten the sustain for this
    # run (the plumbing under test; the threshold itself is measured on long logs).
    monkeypatch.setattr(consistency, "SUSTAIN_S", 10.0)
    cal = _bad_calibration(tmp_path / "cal.toml", params, 3.0)
    r = estimate(shearer, healthy_log, tmp_path / "est", "--calibration", cal, code=5)
    (line,) = [w for w in warnings(r) if "diverged" in w]
    assert "normalised innovations averaged" in line and "outputs written" in line
    meta = pq.read_schema(tmp_path / "est.parquet").metadata
    (d,) = json.loads(meta[b"diverged"])
    assert d["mean_nis_per_row"] > RATIO_LIMIT and d["duration_s"] >= 10.0
    assert (tmp_path / "est.mcap").exists()
    # the same log with its right calibration is consistent
    good = _bad_calibration(tmp_path / "good.toml", params, 1.0)
    estimate(shearer, healthy_log, tmp_path / "ok", "--calibration", good, code=0)


def test_state_no_longer_finite_exits_5(shearer: Invoke, healthy_log: Path, tmp_path: Path,
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    import estimator.pipeline

    def diverge(*_args: object, **_kwargs: object) -> None:
        raise DivergedError("the estimator diverged 3.1 s into the log (state no longer "
                            "finite)")

    monkeypatch.setattr(estimator.pipeline, "run_engine", diverge)
    r = estimate(shearer, healthy_log, tmp_path / "est", code=5)
    assert "state no longer finite" in error_line(r)
    assert not list(tmp_path.glob("est*"))


@pytest.mark.slow
def test_divergence_on_a_long_simulated_log(shearer: Invoke, params: ShearerParams,
                                            tmp_path: Path) -> None:
    """The real thresholds: 6.5 min of plain coal, wrong calibration -> exit 5; right -> 0."""
    from sim import simulate

    log = tmp_path / "pc.mcap"
    simulate("plain-coal", 390.0, 3, params, log)
    cal = _bad_calibration(tmp_path / "cal.toml", params, 3.0)
    r = estimate(shearer, log, tmp_path / "bad", "--calibration", cal, code=5, args=())
    assert any("diverged" in w for w in warnings(r))
    estimate(shearer, log, tmp_path / "good", code=0, args=())
