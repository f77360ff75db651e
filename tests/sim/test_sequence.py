"""A sequence of shifts of one machine: what carries over from one shift to the next."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from formats import LogReader
from model.params import ShearerParams
from sim.scenarios import PickFailure
from sim.sequence import (
    SequenceSettings,
    carry_over,
    first_state,
    scenario_of,
    simulate_sequence,
)


def test_lost_picks_stay_lost_until_maintenance(params: ShearerParams) -> None:
    settings = SequenceSettings(maintenance_every=2)
    s0 = first_state(params, seed=5, settings=settings)
    sc0 = scenario_of(s0, params, 5, 1200.0)
    # two picks lost in the first shift, one after its end (not lost in it)
    sc0 = dataclasses.replace(sc0, pick_failures=(
        PickFailure(100.0, "left", 3), PickFailure(900.0, "right", 40),
        PickFailure(1300.0, "left", 9)))
    s1 = carry_over(s0, sc0, (0.01, 0.02), params, settings)
    assert s1.lost_picks == (("left", 3), ("right", 40))
    assert s1.wear == (0.01, 0.02)
    assert not s1.maintenance_before
    assert s1.start_offset_s == pytest.approx(params.shift.duration)
    assert s1.advance_m == pytest.approx(len(sc0.passes) * params.drum.web)

    sc1 = scenario_of(s1, params, 5, 1200.0)
    at_start = {(f.drum, f.pick_index) for f in sc1.pick_failures if f.t_s == 0.0}
    assert at_start == {("left", 3), ("right", 40)}
    assert len({(f.drum, f.pick_index) for f in sc1.pick_failures}) == len(sc1.pick_failures)
    assert sc1.initial_wear == (0.01, 0.02)
    assert sc1.start_offset_s == s1.start_offset_s
    assert sc1.seed != sc0.seed
    meta = dict(sc1.metadata)
    assert meta["lost_picks_at_start"] == "left:3,right:40"
    assert meta["maintenance_before"] == "false"

    # the second production shift ends: a maintenance shift replaces the picks and the wear
    s2 = carry_over(s1, sc1, (0.03, 0.04), params, settings)
    assert s2.maintenance_before
    assert s2.lost_picks == () and s2.wear == (0.0, 0.0)
    assert s2.start_offset_s == pytest.approx(s1.start_offset_s + 2 * params.shift.duration)
    sc2 = scenario_of(s2, params, 5, 1200.0)
    assert not [f for f in sc2.pick_failures if f.t_s == 0.0]
    assert dict(sc2.metadata)["maintenance_before"] == "true"


def test_bands_drift_with_the_face_advance(params: ShearerParams) -> None:
    s0 = first_state(params, seed=2)
    assert s0.bands, "the seed's face has rock bands"
    later = dataclasses.replace(s0, advance_m=10.0)
    b0 = scenario_of(s0, params, 2, 600.0).bands
    b1 = scenario_of(later, params, 2, 600.0).bands
    assert b0 == s0.bands
    assert b1 is not None and b0 is not None
    moved = [abs(a.start_m - b.start_m) for a, b in zip(b0, b1, strict=False)]
    assert max(moved) > 1.0   # about 10 m times each band's drift rate (sd 1 m/m)
    for b in b1:
        assert 0.0 <= b.start_m < b.end_m <= params.seam.face_length


def test_simulated_sequence_carries_state(tmp_path: Path, params: ShearerParams) -> None:
    machine = dataclasses.replace(params, faults=dataclasses.replace(
        params.faults, lost_pick_rate=400.0))   # about one loss a drum in 90 s
    summaries = simulate_sequence(2, 90.0, 3, machine, tmp_path)
    assert [s.path.name for s in summaries] == ["shift-01.mcap", "shift-02.mcap"]
    metas = []
    for s in summaries:
        with LogReader(s.path) as r:
            metas.append(r.metadata)
    sc = [m["shearer.scenario"] for m in metas]
    assert int(sc[1]["start_time_ns"]) - int(sc[0]["start_time_ns"]) == round(
        params.shift.duration * 1e9)
    lost_first = {(e["drum"], e["pick_index"]) for e in summaries[0].events
                  if e["kind"] == "pick_failure"}
    assert lost_first
    carried = {(d, int(p)) for d, p in (x.split(":") for x in
                                        sc[1]["lost_picks_at_start"].split(","))}
    assert carried == lost_first
    truth = json.loads(metas[1]["shearer.truth"]["events"])
    t0 = int(sc[1]["start_time_ns"])
    at_zero = {(e["drum"], e["pick_index"]) for e in truth
               if e["kind"] == "pick_failure" and e["start_time_ns"] == t0}
    assert at_zero == lost_first
    wear = tuple(float(w) for w in sc[1]["wear_at_start"].split(","))
    assert max(wear) > 0.0   # the drums cut in the first shift
    assert wear == pytest.approx(summaries[0].final_wear, abs=1e-6)
    assert summaries[1].final_wear[0] >= wear[0] and summaries[1].final_wear[1] > wear[1]


def test_cli_shifts(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from shearer_cli.main import app

    out = tmp_path / "week"
    res = CliRunner().invoke(app, ["simulate", "--scenario", "shift", "--shifts", "2",
                                   "--duration", "10s", "-o", str(out), "--quiet"])
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in out.iterdir()) == ["shift-01.mcap", "shift-02.mcap"]
    again = CliRunner().invoke(app, ["simulate", "--scenario", "shift", "--shifts", "2",
                                     "--duration", "10s", "-o", str(out), "--quiet"])
    assert again.exit_code == 2 and "already exists" in again.output
    bad = CliRunner().invoke(app, ["simulate", "--scenario", "demo", "--shifts", "2",
                                   "-o", str(tmp_path / "x")])
    assert bad.exit_code == 2 and "--shifts needs --scenario shift" in bad.output
