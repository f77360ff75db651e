"""A silence of every channel longer than the prediction bridges (BRIDGE_S).

Over a 10 s silence the prediction's covariance grew until the state was no longer
finite (exit 5, no output). The estimate now stops at the silence, holds NaN forces and
no measurement rows there (the ``gap`` column), and starts again from its prior at the
first data after it (metadata ``restarts``, a warning); exit 0.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from estimator.pipeline import BRIDGE_S
from model.params import ShearerParams
from tests.estimator.synthetic import T0_NS, generate

from .conftest import Invoke, estimate, warnings
from .logs import Span, select, variant, write

S = 1_000_000_000
FORCES = ("F_nl", "F_nr", "F_xl", "F_xr", "F_yl", "F_yr", "T_cl", "T_cr")


@pytest.fixture(scope="module")
def long_span(params: ShearerParams) -> Span:
    data, _ = generate(params, 50.0, 20261224)
    return data


@pytest.mark.parametrize("silence_s", [10.0, 25.0])
def test_a_long_silence_restarts_the_estimate(shearer: Invoke, long_span: Span,
                                              tmp_path: Path, silence_s: float) -> None:
    start = T0_NS + 15 * S

    def silence(s: Span) -> None:
        for cols in s.values():
            t = np.asarray(cols["log_time_ns"])
            select(cols, (t < start) | (t >= start + round(silence_s * S)))

    log = write(tmp_path / "silent.mcap", variant(long_span, silence))
    r = estimate(shearer, log, tmp_path / "est", args=(), code=0)
    assert any("started again from its prior" in w for w in warnings(r))
    table = pq.read_table(tmp_path / "est.parquet")
    t = table.column("log_time_ns").to_numpy()
    f = np.column_stack([table.column(n).to_numpy() for n in FORCES])
    gap = table.column("gap").to_numpy()
    inside = (t > start + S // 2) & (t < start + round(silence_s * S) - S // 2)
    assert np.isnan(f[inside]).all() and gap[inside].all()
    after = t > start + round(silence_s * S) + 5 * S
    before = t < start
    assert np.isfinite(f[after]).all() and np.isfinite(f[before]).all()
    # after the restart the forces settle where they were before the silence (the
    # synthetic loads are steps plus harmonics of one level): mean within 3 %
    for j in range(8):
        a, b = f[before][-100:, j].mean(), f[after][-100:, j].mean()
        assert abs(a - b) <= 0.03 * abs(a), (FORCES[j], a, b)
    (restart,) = json.loads(pq.read_schema(tmp_path / "est.parquet").metadata[b"restarts"])
    assert restart["after_silence_s"] == pytest.approx(silence_s, abs=0.1)


def test_a_silence_within_the_bridge_is_predicted_across(shearer: Invoke, long_span: Span,
                                                         tmp_path: Path) -> None:
    start = T0_NS + 15 * S

    def silence(s: Span) -> None:
        for cols in s.values():
            t = np.asarray(cols["log_time_ns"])
            select(cols, (t < start) | (t >= start + round(0.6 * BRIDGE_S * S)))

    log = write(tmp_path / "short.mcap", variant(long_span, silence))
    r = estimate(shearer, log, tmp_path / "est", code=0)
    assert not any("started again" in w for w in warnings(r))
    table = pq.read_table(tmp_path / "est.parquet")
    assert np.isfinite(table.column("F_nl").to_numpy()).all()
    assert json.loads(pq.read_schema(tmp_path / "est.parquet").metadata[b"restarts"]) == []


def test_a_clock_set_back_by_10_s_drops_the_overlap_and_restarts(
        shearer: Invoke, long_span: Span, tmp_path: Path) -> None:
    # the 10 s recorded twice are dropped (data lost: exit 4); what is left around them
    # is a silence beyond the bridge, so the estimate restarts after it
    def set_back(s: Span) -> None:
        for cols in s.values():
            t = cols["log_time_ns"]
            cols["log_time_ns"] = np.where(t >= T0_NS + 25 * S, t - 10 * S, t)

    log = write(tmp_path / "back.mcap", variant(long_span, set_back))
    r = estimate(shearer, log, tmp_path / "est", code=4)
    assert any("time went backwards" in w for w in warnings(r))
    assert any("started again from its prior" in w for w in warnings(r))
    table = pq.read_table(tmp_path / "est.parquet")
    t = (table.column("log_time_ns").to_numpy() - T0_NS) / S
    f = table.column("F_nl").to_numpy()
    assert np.isfinite(f[t > 32]).all() and np.isfinite(f[t < 14]).all()
