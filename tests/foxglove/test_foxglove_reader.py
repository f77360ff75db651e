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
