"""Self-scoring against truth events: matching rules, latency, face errors."""

from __future__ import annotations

import numpy as np
import pytest

from report.detect import ReportEvent
from report.scoring import face_offset, score

S = 1_000_000_000
T0 = 1_767_592_800 * S


def _pick(drum: str, t_s: float, detect_s: float, face: float, index: int) -> ReportEvent:
    return ReportEvent("pick_failure", drum, T0 + int(t_s * S), None, face, None, 0.99,
                       T0 + int(detect_s * S), {"pick_index": index, "pick_angle_rad": 1.0})


def _seam(drum: str, a: float, b: float, fa: float, fb: float, contact: str) -> ReportEvent:
    return ReportEvent("out_of_seam", drum, T0 + int(a * S), T0 + int(b * S), fa, fb, 0.9,
                       T0 + int(a * S), {"contact": contact})


def _truth_pick(drum: str, t_s: float, face: float, index: int) -> dict[str, object]:
    return {"kind": "pick_failure", "drum": drum, "start_time_ns": T0 + int(t_s * S),
            "end_time_ns": None, "face_start_m": face, "face_end_m": None,
            "pick_index": index, "pick_angle_rad": 1.1}


def _truth_seam(drum: str, a: float, b: float, fa: float, fb: float, contact: str,
                depth: float) -> dict[str, object]:
    return {"kind": "out_of_seam", "drum": drum, "start_time_ns": T0 + int(a * S),
            "end_time_ns": T0 + int(b * S), "face_start_m": fa, "face_end_m": fb,
            "contact": contact, "depth_m": depth}


def test_pick_matching_latency_and_errors() -> None:
    truth = [_truth_pick("right", 100, 110.0, 12), _truth_pick("left", 200, 120.0, 5),
             _truth_pick("left", 900, 150.0, 7)]
    det = [_pick("right", 101, 106, 10.2, 12),    # found, 6 s late
           _pick("left", 203, 210, 20.5, 4),      # found, wrong index
           _pick("right", 500, 505, 40.0, 30)]    # nothing lost on the right then
    revs = T0 + (S * np.arange(0.0, 1000.0, 1.35)).astype(np.int64)
    cut = {"right": revs, "left": revs}
    sc = score(det, truth, offset_m=100.0, end_ns=T0 + 1000 * S, cutting_times=cut)["pick_failure"]
    assert (sc["true"], sc["detected"], sc["matched"]) == (3, 3, 2)
    assert sc["recall"] == pytest.approx(2 / 3, abs=1e-4)
    assert sc["precision"] == pytest.approx(2 / 3, abs=1e-4)
    assert sc["latency_s"]["median"] == pytest.approx(8.0)
    # 6 s and 10 s of cutting at 1.35 s a revolution: 4 and 7 revolutions
    assert (sc["latency_revolutions"]["median"], sc["latency_revolutions"]["max"]) == (5.5, 7.0)
    assert sc["face_error_m"]["median"] == pytest.approx(0.35, abs=1e-6)
    assert sc["pick_index_correct"] == 0.5
    assert sc["angle_error_rad"]["max"] == pytest.approx(0.1)
    assert [m["start_time_ns"] for m in sc["missed"]] == [T0 + 900 * S]
    assert len(sc["false"]) == 1


def test_pick_lost_after_the_drums_last_cutting_revolution_is_not_scored() -> None:
    # the left drum stops cutting at 600 s; a pick it loses at 700 s leaves no trace
    truth = [_truth_pick("left", 200, 120.0, 5), _truth_pick("left", 700, 150.0, 7)]
    det = [_pick("left", 201, 205, 20.5, 5)]
    revs = T0 + (S * np.arange(0.0, 600.0, 1.35)).astype(np.int64)
    sc = score(det, truth, offset_m=100.0, end_ns=T0 + 1000 * S,
               cutting_times={"left": revs, "right": revs})["pick_failure"]
    assert (sc["true"], sc["matched"], sc["recall"]) == (1, 1, 1.0)
    assert [m["start_time_ns"] for m in sc["not_scored"]] == [T0 + 700 * S]
    assert sc["missed"] == []


def test_seam_overlap_matching_and_acceptance_subset() -> None:
    truth = [_truth_seam("right", 100, 140, 110.0, 114.0, "roof", 0.15),
             _truth_seam("left", 300, 310, 130.0, 131.0, "floor", 0.2),    # 1 m: not in subset
             _truth_seam("left", 500, 560, 150.0, 156.0, "floor", 0.05)]   # shallow
    det = [_seam("right", 101, 139, 10.2, 13.9, "roof"),
           _seam("left", 501, 559, 50.1, 55.8, "roof"),      # wrong contact
           _seam("right", 800, 810, 70.0, 71.0, "roof")]     # false
    sc = score(det, truth, offset_m=100.0, end_ns=T0 + 1000 * S, cutting_times={})["out_of_seam"]
    assert (sc["true"], sc["detected"], sc["found"]) == (3, 3, 2)
    assert sc["precision"] == pytest.approx(2 / 3, abs=1e-4)
    assert sc["acceptance_subset"]["true"] == 1 and sc["acceptance_subset"]["found"] == 1
    assert sc["face_start_error_m"]["max"] == pytest.approx(0.2, abs=1e-6)
    assert sc["face_end_error_m"]["max"] == pytest.approx(0.2, abs=1e-6)
    assert sc["contact_correct"] == 0.5
    assert sc["shallowest_found_depth_m"] == 0.05
    assert [m["start_time_ns"] for m in sc["missed"]] == [T0 + 300 * S]


def test_face_offset_from_the_truth_events() -> None:
    t = T0 + S * np.arange(0, 100, dtype=np.int64)
    face = 0.1 * np.arange(100.0)
    truth = [_truth_pick("left", 20, 107.0, 1), _truth_seam("left", 50, 60, 110.0, 111.0,
                                                              "roof", 0.1)]
    assert face_offset(truth, t, face) == pytest.approx(105.0)
    assert face_offset([], t, face) == 0.0


def test_seam_episode_reported_in_pieces_is_scored_from_its_first_to_its_last() -> None:
    # The machine stood from 120 s to 400 s inside one true episode (the truth goes on,
    # the report ends an episode at a pause): two detections, both correct; the start
    # is the first one's, the end the second one's.
    truth = [_truth_seam("right", 100, 460, 110.0, 116.0, "floor", 0.3)]
    det = [_seam("right", 101, 118, 10.1, 11.9, "floor"),
           _seam("right", 401, 459, 12.2, 15.9, "floor")]
    sc = score(det, truth, offset_m=100.0, end_ns=T0 + 1000 * S, cutting_times={})["out_of_seam"]
    assert (sc["true"], sc["detected"], sc["found"]) == (1, 2, 1)
    assert sc["precision"] == 1.0
    assert sc["face_start_error_m"]["max"] == pytest.approx(0.1, abs=1e-6)
    assert sc["face_end_error_m"]["max"] == pytest.approx(0.1, abs=1e-6)
    assert sc["matches"][0]["detections"] == 2
