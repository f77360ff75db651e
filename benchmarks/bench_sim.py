"""Simulator throughput: a shift slice (or a whole shift) including writing the log.

Not a test: run it by hand, e.g.::

    python benchmarks/bench_sim.py                 # 10-minute slice of `shift`, extrapolated
    python benchmarks/bench_sim.py --duration 8h   # the whole shift
    /usr/bin/time -v python benchmarks/bench_sim.py --duration 8h   # with peak RSS

It reports the wall time (after a short warm-up that compiles the kernels), the speed
over real time, the extrapolated time of an 8-hour shift, the log size and the peak
resident memory of this process.
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path

from model.params import load_params
from sim import build_scenario, parse_duration, write_log


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", default="10min", help="simulated time (e.g. 10min, 8h)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--keep", type=Path, default=None, help="keep the log here")
    args = parser.parse_args()
    params = load_params()
    duration_s = parse_duration(args.duration)
    with tempfile.TemporaryDirectory() as tmp:
        warm = build_scenario("shift", params, args.seed, 2.0)
        write_log(warm, params, Path(tmp) / "warm.mcap")   # compile (or load) the kernels
        out = args.keep or Path(tmp) / "shift.mcap"
        scenario = build_scenario("shift", params, args.seed, duration_s)
        t0 = time.perf_counter()
        summary = write_log(scenario, params, out, overwrite=True)
        wall = time.perf_counter() - t0
        size = out.stat().st_size
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    shift_s = params.shift.duration
    print(f"simulated   {duration_s:9.0f} s  ({summary.messages} messages)")
    print(f"wall        {wall:9.1f} s  -> {duration_s / wall:6.1f} x real time")
    print(f"8 h shift   {wall * shift_s / duration_s:9.0f} s  (extrapolated)")
    print(f"log size    {size / 1e6:9.1f} MB  ({size / 1e6 * shift_s / duration_s:.0f} MB / 8 h)")
    print(f"peak RSS    {rss_mb:9.0f} MB")


if __name__ == "__main__":
    main()
