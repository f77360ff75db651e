"""Benchmark `shearer estimate`: real-time factors of the filter, the smoother and the
filterpy reference engine on the same log, plus peak memory.

Usage (from the repository root)::

    python benchmarks/bench_estimate.py [LOG] [--design NAME] [--reference-s S]

Without LOG it simulates plain-coal (seed 1, 120 s) into a temporary directory. Runs on
one core: BLAS is limited to one thread, as the estimator's process does by default.
Each figure is the best of ``--repeat`` runs (``--reference-repeat`` for filterpy), in
process CPU time (what one core spends, any threads included; less affected by other work
on the machine than wall time, though not immune: that work shares the caches and cores,
so the load average is printed too) and in wall time.
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from pathlib import Path

from threadpoolctl import threadpool_limits


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("log", nargs="?")
    ap.add_argument("--design", default="harmonic7-step-normal")
    ap.add_argument("--reference-s", type=float, default=0.0,
                    help="seconds of log for the engine comparison (0: the whole log, "
                         "the issue's 'same log'; a short slice weighs the fixed costs "
                         "of reading and writing more)")
    ap.add_argument("--repeat", type=int, default=7,
                    help="runs of each numba figure; the best counts (on a shared machine "
                         "the best of 3 still varied by 40 %%)")
    ap.add_argument("--reference-repeat", type=int, default=3,
                    help="runs of the filterpy engine (~6 s each); the best counts")
    args = ap.parse_args()
    from estimator.pipeline import EstimateOptions, estimate_log
    from formats import LogReader, LogWriter
    from model.params import load_params

    params = load_params()
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(args.log) if args.log else Path(tmp) / "plain-coal.mcap"
        if not args.log:
            from sim import simulate

            simulate("plain-coal", 120.0, 1, params, log)
        # warm the numba caches (compilation is not what we measure)
        estimate_log(log, Path(tmp) / "warm", params,
                     EstimateOptions(design=args.design, smoother=True), overwrite=True)
        def best(path: Path, opts: EstimateOptions, repeat: int) -> tuple[float, float, float]:
            """(log duration, CPU s, wall s) of the best of ``repeat`` runs."""
            cpu, wall = [], []
            for _ in range(repeat):
                t, c = time.perf_counter(), time.process_time()
                r = estimate_log(path, Path(tmp) / "est", params, opts, overwrite=True)
                cpu.append(time.process_time() - c)
                wall.append(time.perf_counter() - t)
            return r.duration_s, min(cpu), min(wall)

        with threadpool_limits(1):
            for smoother in (False, True):
                dur, cpu, wall = best(log, EstimateOptions(design=args.design,
                                                           smoother=smoother), args.repeat)
                name = "smoother" if smoother else "filter  "
                print(f"{name} {args.design}: {dur:.0f} s of log in {cpu:.2f} s CPU "
                      f"({wall:.2f} s wall) = {dur / cpu:.0f}x real time")
            # both engines on the same log without its truth channels (or a slice of it)
            short = Path(tmp) / "short.mcap"
            with LogReader(log) as reader:
                t0 = reader.time_range[0]
                t1 = (t0 + int(args.reference_s * 1e9) if args.reference_s > 0
                      else reader.time_range[1] + 1)
                with LogWriter(short, overwrite=True) as w:
                    chans = {}
                    for topic, info in reader.channels.items():
                        if topic.startswith("/truth"):
                            continue
                        chans[topic] = w.add_channel(topic, info.msgtype,
                                                     frame_id=info.frame_id or "")
                        cols = reader.read_columns(topic, None, t0, t1)
                        data = {k: v for k, v in cols.data.items()
                                if not k.startswith("header")}
                        w.write_columns(chans[topic], cols.log_time_ns, data)
            cpus = {}
            for engine in ("numba", "filterpy"):
                dur, cpu, wall = best(short, EstimateOptions(design=args.design,
                                                             smoother=False, engine=engine),
                                      args.repeat if engine == "numba"
                                      else args.reference_repeat)
                cpus[engine] = cpu
                print(f"engine {engine:8} (filter, {dur:.0f} s): {cpu:.2f} s CPU "
                      f"({wall:.2f} s wall) = {dur / cpu:.0f}x real time")
            print(f"numba vs filterpy: {cpus['filterpy'] / cpus['numba']:.1f}x faster")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak resident memory {peak:.0f} MB")
    # other work on the machine slows even the CPU time (shared caches and cores)
    print("load average (1, 5, 15 min) at the end: "
          + ", ".join(f"{x:.2f}" for x in os.getloadavg()))


if __name__ == "__main__":
    main()
