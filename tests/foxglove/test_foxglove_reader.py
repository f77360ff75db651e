"""Our logs open in Foxglove's own MCAP reader and ROS 2 CDR decoder (TypeScript, npm).

Needs Node.js and npm (on every machine of this project's kind; CI has them). The npm
packages install once per test session into a temporary directory.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from model.params import ShearerParams

HERE = Path(__file__).parent
pytestmark = pytest.mark.skipif(shutil.which("npm") is None or shutil.which("node") is None,
                                reason="Node.js and npm are needed for Foxglove's TS decoder")


@pytest.fixture(scope="session")
def checker(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("foxglove")
    for name in ("package.json", "check_log.mjs"):
        shutil.copy(HERE / name, d / name)
    subprocess.run(["npm", "install", "--no-audit", "--no-fund", "--silent"], cwd=d,
                   check=True, timeout=600, capture_output=True)
    return d


def check(checker: Path, log: Path) -> dict:  # type: ignore[type-arg]
    out = subprocess.run(["node", "check_log.mjs", str(log)], cwd=checker, check=True,
                         timeout=600, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


def test_simulated_log_decodes_in_foxglove(checker: Path, tmp_path: Path,
                                           params: ShearerParams) -> None:
    from sim import simulate

    log = tmp_path / "demo.mcap"
    simulate("demo", 12.0, 3, params, log)
    result = check(checker, log)
    assert result["bad"] == []
    assert result["topics"]["/truth/forces"] == 12 * 200
    assert result["topics"]["/imu/arm_left"] == 12 * 200
    assert result["topics"]["/inclinometer"] == 12 * 20


def test_estimate_output_decodes_in_foxglove(checker: Path, tmp_path: Path,
                                             params: ShearerParams) -> None:
    from estimator.pipeline import EstimateOptions, estimate_log
    from sim import simulate

    log = tmp_path / "demo.mcap"
    simulate("demo", 12.0, 3, params, log)
    res = estimate_log(log, tmp_path / "est", params,
                       EstimateOptions(design="harmonic7", smoother=False))
    result = check(checker, res.mcap)
    assert result["bad"] == []
    assert result["topics"]["/estimate/forces"] == res.n_steps


def test_report_events_decode_in_foxglove(checker: Path, tmp_path: Path) -> None:
    """events.mcap: the events as foxglove_msgs/msg/Log, the forces beside them."""
    import numpy as np

    from report.events_mcap import FORCE_RATE_HZ, write_events_mcap

    t0 = 1_767_592_800 * 10**9
    t = t0 + 20_000_000 * np.arange(1000, dtype=np.int64)       # 20 s at 50 Hz
    forces = {f: np.full(t.size, 1e3 * (k + 1)) for k, f in enumerate(
        ("F_nl", "F_nr", "F_xl", "F_xr", "F_yl", "F_yr", "T_cl", "T_cr"))}
    base = {"start_time_ns": t0 + 5 * 10**9, "start_time": "2026-01-05T06:00:05.000+00:00",
            "face_start_m": 4.9, "maingate_start_m": 104.9, "shield_start": 60,
            "confidence": 0.99, "drum": "right"}
    doc = {"input": {"time_zone": "UTC", "face_frame": {"source": "log"}, "estimate": "e",
                     "log": None},
           "summary": {"verdict": "Found 1 lost pick and 1 out-of-seam episode."},
           "events": [
               {**base, "kind": "pick_failure", "end_time_ns": None, "face_end_m": None,
                "maingate_end_m": None, "shield_end": None, "pick_index": 12,
                "pick_angle_rad": 1.16, "pick_index_probability": 0.4},
               {**base, "kind": "out_of_seam", "start_time_ns": t0 + 9 * 10**9,
                "end_time_ns": t0 + 15 * 10**9, "face_end_m": 7.0, "maingate_end_m": 107.0,
                "shield_end": 62, "contact": "roof", "severity": 0.2}]}
    out = tmp_path / "events.mcap"
    write_events_mcap(out, doc, t, forces, overwrite=False)
    result = check(checker, out)
    assert result["bad"] == []
    assert result["topics"]["/report/events"] == 3          # two starts, one end
    assert result["topics"]["/report/forces"] == int(20 * FORCE_RATE_HZ)
    logs = result["logs"]
    assert [x["level"] for x in logs] == [3, 3, 2]           # WARNING, WARNING, INFO
    assert "lost pick 12" in logs[0]["message"] and "104.9 m (shield 60)" in logs[0]["message"]
    assert "roof contact" in logs[1]["message"] and "shields 60-62" in logs[1]["message"]
    assert logs[0]["sec"] * 10**9 + logs[0]["nanosec"] == t0 + 5 * 10**9
    assert int(logs[0]["log_time"]) == t0 + 5 * 10**9
