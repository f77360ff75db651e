"""`shearer report LOG.mcap`: the estimate is made first (the README's main job)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from model.params import ShearerParams
from shearer_cli.main import app
from sim import simulate


@pytest.fixture(scope="module")
def short_demo(tmp_path_factory: pytest.TempPathFactory, params: ShearerParams) -> Path:
    """The demo's first 75 s: start-up and the lost pick at 55 s."""
    path = tmp_path_factory.mktemp("chain") / "demo75.mcap"
    simulate("demo", 75.0, 9, params, path)
    return path


def test_report_of_a_log(short_demo: Path, tmp_path: Path) -> None:
    out = tmp_path / "rep"
    r = CliRunner().invoke(app, ["report", str(short_demo), "--out-dir", str(out), "--json",
                                 "--fail-on", "pick_failure", "--timings"])
    assert r.exit_code == 1, r.output       # the lost pick was found
    doc = json.loads(r.stdout)
    assert (out / "estimate.parquet").exists() and (out / "estimate.mcap").exists()
    assert doc["input"]["design"] == "harmonic7-odd"
    picks = [e for e in doc["events"] if e["kind"] == "pick_failure"]
    assert len(picks) == 1 and picks[0]["drum"] == "right"
    assert doc["score"]["pick_failure"]["recall"] == 1.0
    assert doc["score"]["pick_failure"]["latency_revolutions"]["median"] <= 20
    assert doc["timing_s"]["estimate"] > 0


@pytest.mark.slow
def test_report_of_the_shipped_demo(tmp_path: Path) -> None:
    demo = Path(__file__).parents[2] / "sample_data" / "demo.mcap"
    r = CliRunner().invoke(app, ["report", str(demo), "--out-dir", str(tmp_path), "-q"])
    assert r.exit_code == 0, r.output
    doc = json.loads((tmp_path / "report.json").read_text())
    assert doc["summary"]["events"] == {"pick_failure": 1, "out_of_seam": 2}
    for kind in ("pick_failure", "out_of_seam"):
        assert doc["score"][kind]["recall"] == 1.0
        assert doc["score"][kind]["precision"] == 1.0
