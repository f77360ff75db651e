"""Columnar reads: Columns, field selection, time filters, channel selection, batching."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pytest

from formats import Columns, LogReader, LogWriter
from formats.errors import ChannelNotFoundError, FieldMissingError, SchemaMismatchError

from .helpers import T0_NS


def test_columns_is_a_mapping_with_rows(make_log: Any) -> None:
    cols = LogReader(make_log()).read_columns("/imu")
    assert isinstance(cols, Columns)
    assert list(cols)[:4] == [
        "log_time_ns",
        "header.stamp.sec",
        "header.stamp.nanosec",
        "header.frame_id",
    ]
    assert len(cols) == 17 and cols.num_rows == 300
    assert "angular_velocity.z" in cols and "nope" not in cols
    assert cols.log_time_ns.dtype == np.int64 and cols["log_time_ns"] is cols.log_time_ns
    assert cols["orientation_covariance"].shape == (300, 9)
    assert cols["header.stamp.sec"].dtype == np.int32
    assert cols["header.frame_id"][0] == "imu_arm_left"
    assert (np.diff(cols.log_time_ns) > 0).all()
    with pytest.raises(KeyError):
        cols["nope"]


def test_to_arrow(make_log: Any) -> None:
    table = LogReader(make_log()).read_columns("/imu").to_arrow()
    assert isinstance(table, pa.Table) and table.num_rows == 300
    assert table.schema.field("orientation_covariance").type == pa.list_(pa.float64(), 9)
    assert table.schema.field("header.frame_id").type == pa.string()
    assert table.schema.metadata[b"msgtype"] == b"sensor_msgs/msg/Imu"


def test_field_selection_by_name_and_prefix(make_log: Any) -> None:
    r = LogReader(make_log())
    cols = r.read_columns(
        "/imu", fields=["angular_velocity.z", "linear_acceleration", "log_time_ns"]
    )
    assert cols.fields == (
        "angular_velocity.z",
        "linear_acceleration.x",
        "linear_acceleration.y",
        "linear_acceleration.z",
    )
    full = r.read_columns("/imu")
    assert cols["angular_velocity.z"].tobytes() == full["angular_velocity.z"].tobytes()


def test_missing_field_names_field_topic_and_type(make_log: Any) -> None:
    r = LogReader(make_log())
    with pytest.raises(
        FieldMissingError,
        match=r"field 'angular_velocity\.w' .* topic '/imu' of type sensor_msgs/msg/Imu",
    ):
        r.read_columns("/imu", fields=["angular_velocity.w"])
    with pytest.raises(FieldMissingError, match="torque_middle_nm"):
        r.iter_columns("/cutter", fields=["torque_middle_nm"])  # raised before iterating


def test_missing_channel_lists_channels(make_log: Any) -> None:
    r = LogReader(make_log())
    with pytest.raises(
        ChannelNotFoundError, match=r"no channel '/imu/left'; channels: /cutter, /events, /imu"
    ):
        r.read_columns("/imu/left")
    with pytest.raises(ChannelNotFoundError, match="/nope"):
        r.messages(topics=["/imu", "/nope"])  # raised before iterating


def test_schema_mismatch_when_another_type_is_expected(make_log: Any) -> None:
    r = LogReader(make_log())
    assert r.read_columns("/imu", msgtype="sensor_msgs/Imu").num_rows == 300
    with pytest.raises(
        SchemaMismatchError,
        match=r"channel '/imu' holds sensor_msgs/msg/Imu, expected shearer_msgs/msg/Cutter",
    ):
        r.read_columns("/imu", msgtype="shearer_msgs/msg/Cutter")


def test_schema_mismatch_on_a_different_definition(tmp_path: Path) -> None:
    from mcap_ros2.writer import Writer as Ros2Writer

    path = tmp_path / "old.mcap"
    with path.open("wb") as f:  # an "older" Cutter without torques, as another tool wrote it
        w = Ros2Writer(f)
        schema = w.register_msgdef("shearer_msgs/msg/Cutter", "float64 angle_left_rad\n")
        w.write_message("/cutter", schema, {"angle_left_rad": 1.0}, log_time=T0_NS)
        w.finish()
    r = LogReader(path)
    assert r.read_columns("/cutter")["angle_left_rad"].tolist() == [1.0]
    with pytest.raises(
        SchemaMismatchError, match="different definition of it, expected shearer_msgs/msg/Cutter"
    ):
        r.read_columns("/cutter", msgtype="shearer_msgs/msg/Cutter")


def test_varying_strings_fall_back_to_the_generic_decoder(make_log: Any) -> None:
    r = LogReader(make_log())
    events = r.read_columns("/events")
    assert events.num_rows == 9
    assert events["kind"].dtype == object
    assert events["kind"].tolist()[:3] == ["turnaround", "pick_failure", "turnaround"]
    assert events["drum"].tolist()[:3] == ["", "left", "leftleft"]
    assert events.equals(r.read_columns("/events", fast=False))


def test_time_filters_are_half_open(make_log: Any) -> None:
    r = LogReader(make_log())
    t = r.read_columns("/imu").log_time_ns
    start, end = int(t[10]), int(t[250])
    cols = r.read_columns("/imu", start_ns=start, end_ns=end)
    assert cols.log_time_ns.tolist() == t[10:250].tolist()
    assert cols.equals(r.read_columns("/imu", start_ns=start, end_ns=end, fast=False))
    got = [tt for _, tt, _ in r.messages("/imu", start_ns=start, end_ns=end)]
    assert got == t[10:250].tolist()
    assert r.read_columns("/imu", start_ns=int(t[-1]) + 1).num_rows == 0
    assert r.read_columns("/imu", end_ns=int(t[0])).num_rows == 0


def test_channel_selection_and_log_time_order(make_log: Any) -> None:
    r = LogReader(make_log())
    everything = list(r.messages())
    assert len(everything) == 429
    times = [t for _, t, _ in everything]
    assert times == sorted(times)
    only = list(r.messages(topics=["/events", "/cutter"]))
    assert {topic for topic, _, _ in only} == {"/events", "/cutter"} and len(only) == 129
    assert [x for x in everything if x[0] != "/imu"] == only
    assert len(list(r.messages("/events"))) == 9


def test_channel_info_metadata_and_time_range(make_log: Any) -> None:
    r = LogReader(make_log())
    info = r.channels["/imu"]
    assert info == ("/imu", "sensor_msgs/msg/Imu", info.schema_text, 300, "imu_arm_left")
    assert info.schema_text.startswith("# This is a message to hold data from an IMU")
    assert r.channels["/events"].frame_id == ""
    assert r.metadata == {"shearer.params": {"file_version": "3", "drum_radius_m": "0.9"}}
    assert r.time_range == (T0_NS, T0_NS + 299 * 5_000_000)
    assert r.profile == "ros2" and r.damage is None


@pytest.mark.parametrize("batch_ns", [10**8, 333_333_333, 10**12])
def test_iter_columns_batches_concatenate_to_read_columns(make_log: Any, batch_ns: int) -> None:
    r = LogReader(make_log())
    whole = r.read_columns("/imu", start_ns=T0_NS + 7)
    batches = list(r.iter_columns("/imu", start_ns=T0_NS + 7, batch_ns=batch_ns))
    assert Columns.concat(batches).equals(whole)
    for b in batches:  # each batch lies in one window
        k = (b.log_time_ns - (T0_NS + 7)) // batch_ns
        assert (k == k[0]).all()
    assert len(batches) == len(np.unique((whole.log_time_ns - T0_NS - 7) // batch_ns))


def test_iter_columns_with_overlapping_chunks_and_equal_times(tmp_path: Path) -> None:
    """Chunks of one channel overlap in time when writes are out of order."""
    path = tmp_path / "ooo.mcap"
    rng = np.random.default_rng(3)
    t = T0_NS + rng.integers(0, 50, size=400) * 1_000_000  # many equal times
    with LogWriter(path, chunk_size=1500) as w:
        ch = w.add_channel("/s", "shearer_msgs/msg/Strain")
        for i in range(0, 400, 37):
            w.write_columns(
                ch,
                t[i : i + 37],
                {"chassis_microstrain": np.arange(i, i + len(t[i : i + 37]), dtype=float)},
            )
    r = LogReader(path)
    whole = r.read_columns("/s")
    order = np.argsort(t, kind="stable")  # equal times keep write (= file) order
    assert whole["chassis_microstrain"].tolist() == order.astype(float).tolist()
    assert whole.equals(r.read_columns("/s", fast=False))
    assert Columns.concat(list(r.iter_columns("/s", batch_ns=7_000_000))).equals(whole)
    assert [m["chassis_microstrain"] for _, _, m in r.messages()] == order.astype(float).tolist()


def test_interleaved_writes_of_many_channels(tmp_path: Path) -> None:
    path = tmp_path / "mix.mcap"
    with LogWriter(path, chunk_size=2000) as w:
        ids = [w.add_channel(f"/s{i}", "shearer_msgs/msg/Inclinometer") for i in range(3)]
        for k in range(200):
            ch = ids[k % 3]
            if k % 2:
                w.write(ch, T0_NS + k, {"pitch_rad": float(k)})
            else:
                w.write_columns(ch, np.array([T0_NS + k]), {"pitch_rad": np.array([float(k)])})
    r = LogReader(path)
    assert [m["pitch_rad"] for _, _, m in r.messages()] == [float(k) for k in range(200)]
    assert r.read_columns("/s1")["pitch_rad"].tolist() == [float(k) for k in range(1, 200, 3)]


def test_reads_share_the_decompression_workers(make_log: Any) -> None:
    """Readers that prefetch share two workers (no pool per read) and read what the
    default reader (no threads) reads; a read abandoned midway leaves no prefetch
    running."""
    import threading

    path = make_log(chunk_size=512)
    first = LogReader(path).read_columns("/imu")
    reader = LogReader(path, prefetch=True)
    for _ in range(5):
        again = reader.read_columns("/imu")
        assert list(again) == list(first)
        for name in first:
            np.testing.assert_array_equal(again[name], first[name])
        LogReader(path, prefetch=True).read_columns("/cutter")
    batches = reader.iter_columns("/imu", batch_ns=50_000_000)
    next(batches)
    batches.close()
    workers = [t for t in threading.enumerate() if t.name.startswith("mcap-reader")]
    assert 1 <= len(workers) <= 2
