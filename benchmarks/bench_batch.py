"""`shearer batch` wall time: in-process, a local Dask cluster, a running scheduler.

Not a test: run it by hand, e.g.::

    python benchmarks/bench_batch.py                          # 4 shifts of 5 min
    python benchmarks/bench_batch.py --shifts 6 --duration 1h # the issue's week sample

It simulates a sequence of shifts (``shearer simulate --scenario shift --shifts N``),
then times, each into a fresh batch directory and as separate processes as a user runs
them: every log through ``shearer report`` one after the other (the sum is what the
batch machinery is compared with), ``shearer batch --jobs 1``, ``--jobs 2`` and
``--scheduler`` to a 2-worker LocalCluster started beforehand (its start-up not timed),
and a rerun of the finished batch (every log skipped).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _run(args: list[str]) -> float:
    t = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", "from shearer_cli.main import app; app()",
                          *args],
                         capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t
    if res.returncode not in (0, 1, 4):
        sys.exit(f"{' '.join(args)}: exit {res.returncode}\n{res.stderr}")
    return wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shifts", type=int, default=4)
    parser.add_argument("--duration", default="5min")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--keep", type=Path, default=None, help="work here, keep it")
    a = parser.parse_args()
    work = a.keep or Path(tempfile.mkdtemp(prefix="bench-batch-"))
    logs = work / "logs"
    if not logs.is_dir() or len(list(logs.glob("*.mcap"))) != a.shifts:
        _run(["simulate", "--scenario", "shift", "--shifts", str(a.shifts), "--duration",
              a.duration, "--seed", str(a.seed), "-o", str(logs), "--quiet", "--force"])
    files = sorted(logs.glob("*.mcap"))
    for d in ("single", "j1", "j2", "sched"):   # fresh batch directories: nothing skipped
        shutil.rmtree(work / d, ignore_errors=True)
    times: dict[str, float] = {}
    singles = [_run(["report", str(f), "-o", str(work / "single" / f.stem), "-q",
                     "--force"]) for f in files]
    times["sum of single reports"] = sum(singles)
    times["batch --jobs 1"] = _run(["batch", str(logs), "-o", str(work / "j1"), "-q",
                                    "--jobs", "1"])
    times["rerun, all skipped"] = _run(["batch", str(logs), "-o", str(work / "j1"), "-q",
                                        "--jobs", "1"])
    times["batch --jobs 2"] = _run(["batch", str(logs), "-o", str(work / "j2"), "-q",
                                    "--jobs", "2"])
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        times["batch --scheduler (2 workers)"] = _run(
            ["batch", str(logs), "-o", str(work / "sched"), "-q", "--scheduler",
             cluster.scheduler_address])
    size = sum(f.stat().st_size for f in files) / 1e6
    print(f"{len(files)} logs of {a.duration} ({size:.0f} MB), {os.cpu_count()} cores, "
          f"load {os.getloadavg()[0]:.1f}")
    for k, v in times.items():
        print(f"  {k:32s} {v:7.1f} s")
    print(f"  single reports: {', '.join(f'{s:.1f}' for s in singles)} s")
    over = times["batch --jobs 1"] - times["sum of single reports"]
    print(f"  batch machinery over the single reports (--jobs 1): {over:+.1f} s "
          f"({100 * over / times['sum of single reports']:+.1f} %)")


if __name__ == "__main__":
    main()
