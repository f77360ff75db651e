"""Fixtures for the formats tests: small logs written into ``tmp_path``."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from formats import LogWriter

from .helpers import T0_NS


@pytest.fixture
def make_log(tmp_path: Path) -> Iterator[Callable[..., Path]]:
    """Write a small multi-channel log; returns its path.

    Channels: ``/imu`` (Imu, columns), ``/cutter`` (Cutter, one by one),
    ``/events`` (Event, varying strings); metadata ``shearer.params``.
    """
    counter = iter(range(1000))

    def make(
        name: str | None = None,
        *,
        n_imu: int = 300,
        n_cutter: int = 120,
        n_events: int = 9,
        chunk_size: int = 4096,
    ) -> Path:
        path = tmp_path / (name or f"log{next(counter)}.mcap")
        rng = np.random.default_rng(7)
        t_imu = T0_NS + np.arange(n_imu, dtype=np.int64) * 5_000_000
        with LogWriter(path, chunk_size=chunk_size) as w:
            imu = w.add_channel("/imu", "sensor_msgs/msg/Imu", frame_id="imu_arm_left")
            cut = w.add_channel("/cutter", "shearer_msgs/msg/Cutter", frame_id="cutter")
            ev = w.add_channel("/events", "shearer_msgs/msg/Event")
            w.add_metadata("shearer.params", {"file_version": "3", "drum_radius_m": "0.9"})
            half = n_imu // 2
            cols = {
                "angular_velocity.z": rng.normal(size=n_imu),
                "linear_acceleration.x": rng.normal(size=n_imu),
                "orientation_covariance": np.tile(np.eye(3).ravel() * 1e-3, (n_imu, 1)),
            }
            w.write_columns(imu, t_imu[:half], {k: v[:half] for k, v in cols.items()})
            for i in range(n_cutter):
                w.write(
                    cut,
                    T0_NS + i * 10_000_000 + 1,
                    {"angle_left_rad": i * 0.01, "torque_right_nm": float(rng.normal())},
                )
            for i in range(n_events):
                w.write(
                    ev,
                    T0_NS + i * 150_000_000 + 3,
                    {
                        "kind": "pick_failure" if i % 2 else "turnaround",
                        "drum": "left" * (i % 3),
                        "phase": "instant",
                        "detail": f'{{"pick": {i}}}',
                    },
                )
            w.write_columns(imu, t_imu[half:], {k: v[half:] for k, v in cols.items()})
        return path

    yield make
