"""The written log: independent decoding, metadata, determinism, events."""

from __future__ import annotations

import collections
import itertools
import json
from pathlib import Path
from typing import Any

import pytest

from model.params import ShearerParams
from sim import build_scenario, simulate, write_log
from tests.sim.conftest import SEED, with_changes

EPOCH_NS = 1_767_592_800_000_000_000  # 2026-01-05T06:00:00Z



def read_all(path: Path, topics: list[str] | None = None,
             ) -> tuple[dict[str, list[Any]], dict[str, dict[str, str]], set[str]]:
    """Decode every message (of ``topics``) with ``mcap_ros2``; re-encoding a few per
    channel gives back the same bytes (no trailing bytes)."""
    from mcap.reader import make_reader
    from mcap_ros2._dynamic import serialize_dynamic
    from mcap_ros2.decoder import DecoderFactory

    factory = DecoderFactory()
    decoded: dict[str, list[Any]] = collections.defaultdict(list)
    skipped: set[str] = set()
    decoders: dict[int, Any] = {}
    encoders: dict[int, Any] = {}
    with path.open("rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(topics=topics):
            assert schema is not None
            if channel.id not in decoders:
                decoders[channel.id] = factory.decoder_for(channel.message_encoding, schema)
                encoders[channel.id] = serialize_dynamic(schema.name, schema.data.decode())
            msg = decoders[channel.id](message.data)
            if len(decoded[channel.topic]) < 3:   # re-encode a few: same bytes, no trailer
                enc = encoders[channel.id][schema.name.replace("/msg/", "/")]
                assert bytes(enc(msg)) == bytes(message.data), channel.topic
            decoded[channel.topic].append((message.log_time, msg))
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return decoded, metadata, skipped


@pytest.fixture(scope="module")
def demo_log(tmp_path_factory: pytest.TempPathFactory, sim_params: ShearerParams) -> Path:
    path = tmp_path_factory.mktemp("log") / "demo.mcap"
    simulate("demo", None, SEED, sim_params, path)
    return path


@pytest.fixture(scope="module")
def short_log(tmp_path_factory: pytest.TempPathFactory, sim_params: ShearerParams) -> Path:
    path = tmp_path_factory.mktemp("log") / "short.mcap"
    simulate("demo", 20.0, SEED, sim_params, path)
    return path


def test_every_message_decodes_with_an_independent_ros2_decoder(short_log: Path) -> None:
    decoded, _, skipped = read_all(short_log)
    rates = {"/imu/chassis_left": 200, "/imu/chassis_right": 200, "/imu/arm_left": 200,
             "/imu/arm_right": 200, "/strain": 200, "/truth/state": 200, "/ins/velocity": 100,
             "/haulage": 100, "/cutter": 100, "/hydraulics": 100, "/inclinometer": 20}
    for topic, rate in rates.items():
        assert len(decoded[topic]) == 20 * rate, topic
    assert not skipped
    imu = decoded["/imu/chassis_left"][10][1]
    assert imu.orientation_covariance[0] == -1.0
    assert imu.linear_acceleration.y == pytest.approx(9.81, abs=0.1)   # specific force
    t0, first = decoded["/imu/chassis_left"][0]
    assert t0 == EPOCH_NS
    assert first.header.stamp.sec == EPOCH_NS // 10**9
    assert first.header.frame_id == "imu_chassis_left"
    # Channels are sampled at their own phases.
    assert decoded["/imu/chassis_right"][0][0] == EPOCH_NS + 1_000_000
    assert decoded["/strain"][0][0] == EPOCH_NS + 4_000_000


def test_metadata_and_events_of_the_demo(demo_log: Path, sim_params: ShearerParams) -> None:
    decoded, metadata, _ = read_all(demo_log, topics=["/truth/events"])
    params = metadata["shearer.params"]
    assert json.loads(params["content"]) == sim_params.to_dict()
    assert params["format_version"] == str(sim_params.format_version)
    assert params["digest"] == sim_params.digest
    scenario = metadata["shearer.scenario"]
    assert scenario["name"] == "demo" and scenario["seed"] == str(SEED)
    assert scenario["start_time"] == "2026-01-05T06:00:00Z"
    truth = metadata["shearer.truth"]
    gains = json.loads(truth["strain_gains"])
    nominal = sim_params.strain.as_array()
    for key, nom in zip(("K_eps_c", "K_eps_l", "K_eps_r"), nominal, strict=True):
        assert abs(gains[key] / nom - 1.0) <= sim_params.faults.strain_gain_max + 1e-12
    events = json.loads(truth["events"])
    kinds = [(e["kind"], e["drum"], e.get("contact")) for e in events]
    assert ("pick_failure", "right", None) in kinds
    assert ("out_of_seam", "right", "roof") in kinds
    assert ("out_of_seam", "left", "floor") in kinds
    for e in events:
        assert e["start_time_ns"] >= EPOCH_NS
        if e["kind"] == "pick_failure":
            assert e["end_time_ns"] is None and 0 <= e["pick_index"] < 44
            assert 0.0 <= e["pick_angle_rad"] < 6.3
        else:
            assert e["end_time_ns"] > e["start_time_ns"]
            assert e["material"] in ("shale", "sandstone") and e["depth_m"] > 0.05
            assert e["face_end_m"] > e["face_start_m"]
    # Each event is seen on its own: none overlaps another in time.
    spans = sorted((e["start_time_ns"], e["end_time_ns"] or 2**63) for e in events
                   if e["kind"] == "out_of_seam")
    assert all(a[1] < b[0] for a, b in itertools.pairwise(spans))
    phases = [(m.kind, m.phase) for _, m in decoded["/truth/events"]]
    assert phases.count(("out_of_seam", "start")) == phases.count(("out_of_seam", "end")) == 2


def test_same_seed_same_bytes_different_seed_different_noise(
        tmp_path: Path, sim_params: ShearerParams) -> None:
    scenario = build_scenario("plain-coal", sim_params, SEED, 2.0)
    paths = [tmp_path / f"{k}.mcap" for k in range(3)]
    write_log(scenario, sim_params, paths[0])
    write_log(scenario, sim_params, paths[1])
    write_log(with_changes(scenario, seed=SEED + 1), sim_params, paths[2])
    assert paths[0].read_bytes() == paths[1].read_bytes()
    a, _, _ = read_all(paths[0], topics=["/strain"])
    c, _, _ = read_all(paths[2], topics=["/strain"])
    strain_a = [m.chassis_microstrain for _, m in a["/strain"]]
    strain_c = [m.chassis_microstrain for _, m in c["/strain"]]
    assert strain_a != strain_c
    assert not list(tmp_path.glob(".*"))   # no temporary files left behind


def test_truth_forces_decode_with_an_independent_ros2_decoder(short_log: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with short_log.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        n = sum(1 for _ in reader.iter_decoded_messages(topics=["/truth/forces"]))
    assert n == 20 * 200
