"""Write synthetic sensor spans as shearer MCAP logs (for pipeline and CLI tests)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from formats import LogWriter

TYPES = {
    "/imu/chassis_left": "sensor_msgs/msg/Imu", "/imu/chassis_right": "sensor_msgs/msg/Imu",
    "/imu/arm_left": "sensor_msgs/msg/Imu", "/imu/arm_right": "sensor_msgs/msg/Imu",
    "/ins/velocity": "shearer_msgs/msg/ChassisVelocity", "/haulage": "shearer_msgs/msg/Haulage",
    "/cutter": "shearer_msgs/msg/Cutter", "/hydraulics": "shearer_msgs/msg/Hydraulics",
    "/inclinometer": "shearer_msgs/msg/Inclinometer", "/strain": "shearer_msgs/msg/Strain",
}


def write_log(path: Path, span: dict, *, skip: tuple[str, ...] = (),
              truth: dict | None = None) -> Path:
    with LogWriter(path, overwrite=True) as w:
        for topic, cols in span.items():
            if topic in skip:
                continue
            ch = w.add_channel(topic, TYPES[topic], frame_id=topic.strip("/").replace("/", "_"))
            data = {k: np.asarray(v) for k, v in cols.items() if k != "log_time_ns"}
            w.write_columns(ch, np.asarray(cols["log_time_ns"]), data)
        if truth is not None:
            ch = w.add_channel("/truth/forces", "shearer_msgs/msg/TruthForces", frame_id="truth")
            names = ("f_nl", "f_nr", "f_xl", "f_xr", "f_yl", "f_yr", "t_cl", "t_cr")
            step = slice(None, None, 5)
            w.write_columns(ch, truth["t_ns"][step],
                            {n: truth["y_f"][step, j] for j, n in enumerate(names)})
    return path
