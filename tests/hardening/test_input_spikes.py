"""One corrupt sample of a known input (haulage force, drive torque, cylinder moment).

The inputs feed the plant directly; a single 1e12 N sample used to drive the state
non-finite and lose the whole estimate (exit 5, no output). It is rejected as a spike,
bridged from its neighbours, counted and warned about; the estimate is the clean one
but for the bridged stretch.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from tests.conftest import assert_close

from .conftest import Invoke, estimate, warnings
from .logs import Span, variant, write

FORCES = ("F_nl", "F_nr", "F_xl", "F_xr", "F_yl", "F_yr", "T_cl", "T_cr")


def _forces(prefix: Path) -> np.ndarray:
    t = pq.read_table(f"{prefix}.parquet", columns=list(FORCES))
    return np.column_stack([t.column(f).to_numpy() for f in FORCES])


@pytest.mark.parametrize(("topic", "field"), [("/haulage", "force_left_n"),
                                              ("/hydraulics", "moment_right_nm"),
                                              ("/cutter", "torque_left_nm")])
def test_one_huge_input_sample_is_bridged(shearer: Invoke, span: Span, healthy_estimate: Path,
                                          tmp_path: Path, topic: str, field: str) -> None:
    def spike(s: Span) -> None:
        v = np.array(s[topic][field], dtype=np.float64)
        v[v.size // 2] = 1e12
        s[topic][field] = v

    log = write(tmp_path / "spike.mcap", variant(span, spike))
    r = estimate(shearer, log, tmp_path / "est", code=0)
    (line,) = [w for w in warnings(r) if "spike" in w]
    assert topic in line and " 1 input sample" in line
    meta = pq.read_schema(tmp_path / "est.parquet").metadata
    assert json.loads(meta[b"input_spikes"]) == {topic: 1}
    got, clean = _forces(tmp_path / "est"), _forces(healthy_estimate)
    scale = np.abs(clean).max(axis=0)
    # one of 2,000 samples bridged by its neighbours: the estimate moves by that sample's
    # noise (0.75 % of full scale; up to 0.24 % of a force's scale at that step)
    assert_close(got / scale, clean / scale, rtol=0, atol=5e-3)


def test_a_healthy_log_has_no_spikes(shearer: Invoke, healthy_log: Path,
                                     tmp_path: Path) -> None:
    r = estimate(shearer, healthy_log, tmp_path / "est", code=0)
    assert not [w for w in warnings(r) if "spike" in w]
    meta = pq.read_schema(tmp_path / "est.parquet").metadata
    assert json.loads(meta[b"input_spikes"]) == {}
