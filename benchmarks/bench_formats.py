"""Benchmark of formats: write_columns throughput, generic decoder vs columnar fast path.

Writes a log of about a million messages on four fixed-layout channels (as a shift
log has: IMU, cutter, haulage, simulator truth), then reads it back three ways:

* ``messages()``: the generic decoder, every message as a dict;
* ``read_columns(fast=False)``: the generic decoder assembled into columns;
* ``read_columns()``: the columnar fast path (one structured dtype per chunk).

Run from the repository root::

    python benchmarks/bench_formats.py [--messages 1000000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from formats import LogReader, LogWriter

T0_NS = 1_700_000_000_000_000_000
#: (topic, type, share of the messages, period [ns], columns written)
CHANNELS = [
    (
        "/truth/forces",
        "shearer_msgs/msg/TruthForces",
        0.4,
        5_000_000,
        ["f_nl", "f_nr", "f_xl", "f_xr", "f_yl", "f_yr", "t_cl", "t_cr", "f_fl", "f_fr"],
    ),
    (
        "/imu/arm_left",
        "sensor_msgs/msg/Imu",
        0.2,
        5_000_000,
        [
            "angular_velocity.x",
            "angular_velocity.y",
            "angular_velocity.z",
            "linear_acceleration.x",
            "linear_acceleration.y",
            "linear_acceleration.z",
        ],
    ),
    (
        "/cutter",
        "shearer_msgs/msg/Cutter",
        0.2,
        10_000_000,
        [
            "angle_left_rad",
            "angle_right_rad",
            "speed_left_rad_s",
            "speed_right_rad_s",
            "torque_left_nm",
            "torque_right_nm",
        ],
    ),
    (
        "/haulage",
        "shearer_msgs/msg/Haulage",
        0.2,
        10_000_000,
        ["speed_m_s", "force_left_n", "force_right_n", "face_position_m"],
    ),
]


def best_of(repeat: int, fn: object) -> float:
    """Shortest wall time of ``repeat`` calls [s] (CPU time of that call in ``CPU``)."""
    assert callable(fn)
    best = (float("inf"), 0.0)
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        best = min(best, (wall, cpu))
    CPU.append(best[1])
    return best[0]


#: CPU seconds (all threads) of the last best_of() calls.
CPU: list[float] = []


def write_log(path: Path, n_total: int, *, block: int) -> tuple[float, float]:
    """Write the log in blocks as a simulator would; return (seconds, 10-float seconds)."""
    rng = np.random.default_rng(42)
    data = {}
    for topic, _msgtype, share, period, names in CHANNELS:
        n = int(n_total * share)
        t = T0_NS + np.arange(n, dtype=np.int64) * period
        # Smooth signals with sensor noise: as compressible as real data.
        cols = {k: np.cumsum(rng.normal(size=n)) * 1e-3 + rng.normal(size=n) * 1e-4 for k in names}
        data[topic] = (t, cols)
    t0 = time.perf_counter()
    ten = 0.0
    with LogWriter(path, overwrite=True) as w:
        ids = {
            topic: w.add_channel(topic, msgtype, frame_id=topic.strip("/").replace("/", "_"))
            for topic, msgtype, *_ in CHANNELS
        }
        n_max = max(len(t) for t, _ in data.values())
        for start in range(0, n_max, block):  # interleave the channels, block by block
            for topic, (t, cols) in data.items():
                stop = min(len(t), start + block)
                if start >= stop:
                    continue
                s0 = time.perf_counter()
                w.write_columns(
                    ids[topic], t[start:stop], {k: v[start:stop] for k, v in cols.items()}
                )
                if topic == "/truth/forces":
                    ten += time.perf_counter() - s0
    return time.perf_counter() - t0, ten


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--messages", type=int, default=1_000_000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--block", type=int, default=20_000, help="rows per write_columns call")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        write_s, ten_s = write_log(path, args.messages, block=args.block)
        reader = LogReader(path)
        n = sum(info.message_count for info in reader.channels.values())
        n_ten = reader.channels["/truth/forces"].message_count
        size_mb = path.stat().st_size / 1e6
        print(f"load average before reading: {os.getloadavg()[0]:.2f} (2 cores)")
        print(f"log: {n} messages on {len(CHANNELS)} channels, {size_mb:.1f} MB")
        print(f"write_columns (all channels, incl. close): {n / write_s / 1e6:6.2f} M msg/s")
        print(
            f"write_columns (TruthForces, 10 floats)   : {n_ten / ten_s / 1e6:6.2f} M msg/s"
            " (encoding + chunking; compression overlaps on worker threads)"
        )

        topics = list(reader.channels)
        generic_msgs_s = best_of(1, lambda: sum(1 for _ in reader.messages()))
        generic_cols_s = best_of(1, lambda: [reader.read_columns(t, fast=False) for t in topics])
        fast_s = best_of(args.repeat, lambda: [reader.read_columns(t) for t in topics])
        fast_some_s = best_of(
            args.repeat, lambda: [reader.read_columns(t, fields=["header.stamp"]) for t in topics]
        )
        for t in topics:  # the two paths agree (bit for bit)
            assert reader.read_columns(t).equals(reader.read_columns(t, fast=False)), t

        rate = {
            "generic messages()": n / generic_msgs_s,
            "generic read_columns(fast=False)": n / generic_cols_s,
            "fast read_columns() all fields": n / fast_s,
            "fast read_columns() two fields": n / fast_some_s,
        }
        cpu = dict(zip(rate, CPU[-4:], strict=True))
        for name, r in rate.items():
            print(
                f"{name:34s}: {r / 1e6:7.3f} M msg/s  ({1e6 / r:7.3f} us/msg wall,"
                f" {cpu[name] / n * 1e6:7.3f} us/msg CPU)"
            )
        fast = rate["fast read_columns() all fields"]
        print(f"fast path / generic messages()    : {fast / rate['generic messages()']:5.1f} x")
        ratio = fast / rate["generic read_columns(fast=False)"]
        print(f"fast path / generic read_columns  : {ratio:5.1f} x")
        # Per-channel fast-path rates (bigger messages cost more to decompress).
        for t in topics:
            k = reader.channels[t].message_count
            s = best_of(args.repeat, lambda t=t: reader.read_columns(t))
            g = best_of(1, lambda t=t: sum(1 for _ in reader.messages(t)))
            print(
                f"  {t:16s} {k:8d} msgs  fast {k / s / 1e6:6.2f} M msg/s"
                f"   generic {k / g / 1e6:6.3f} M msg/s   {g / s:5.1f} x"
            )


if __name__ == "__main__":
    main()
