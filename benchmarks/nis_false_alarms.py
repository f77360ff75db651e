"""Measure the divergence test of :mod:`estimator.consistency` on estimate outputs.

For each ``PREFIX.parquet`` written by ``shearer estimate`` (of healthy logs, to measure
false alarms; of sabotaged ones, to see detections), prints the hours of log, the
5-s windows whose time-average NIS per row exceeds the limit, the longest run of them,
the largest fraction of such windows in any sustain-long stretch, and what the test
flags. Run from the repository root::

    python benchmarks/nis_false_alarms.py est/*.parquet
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from estimator import consistency as C


def _windows(path: Path) -> tuple[np.ndarray, np.ndarray, float]:
    table = pq.read_table(path, columns=["nis", "rows"])
    meta = table.schema.metadata or {}
    dt = float(meta.get(b"dt_s", b"0.02"))
    nis = table.column("nis").to_numpy()
    rows = table.column("rows").to_numpy().astype(np.float64)
    steps = max(1, round(C.WINDOW_S / dt))
    w = np.arange(nis.size) // steps
    used = rows > 0
    n = int(w[-1]) + 1 if w.size else 0
    return (np.bincount(w[used], nis[used], n), np.bincount(w[used], rows[used], n),
            nis.size * dt)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("parquet", nargs="+", type=Path)
    args = parser.parse_args()
    need = round(C.SUSTAIN_S / C.WINDOW_S)
    total_h = 0.0
    flagged = 0
    print(f"limit {C.RATIO_LIMIT:g} per row, windows {C.WINDOW_S:g} s, "
          f"{C.HIGH_FRACTION:.0%} of {C.SUSTAIN_S:g} s")
    for path in args.parquet:
        nis, rows, duration = _windows(path)
        total_h += duration / 3600
        ok = rows > 0
        ratio = nis[ok] / rows[ok]
        high = ratio > C.RATIO_LIMIT
        longest = run = 0
        for h in high:
            run = run + 1 if h else 0
            longest = max(longest, run)
        worst = 0.0
        if high.size >= need:
            worst = float(np.convolve(high, np.ones(need), "valid").max() / need)
        found = C.diverged_windows(nis, rows)
        flagged += len(found)
        print(f"{path.name:32s} {duration / 3600:5.2f} h  high windows {int(high.sum()):4d}  "
              f"longest run {longest * C.WINDOW_S:5.0f} s  worst {C.SUSTAIN_S:g}-s share "
              f"{worst:4.0%}  median ratio {np.median(ratio):.2f}  flagged "
              + (", ".join(f"{a * C.WINDOW_S:.0f}-{(b + 1) * C.WINDOW_S:.0f} s (mean "
                           f"{m:.1f})" for a, b, m, _ in found) or "nothing"))
    print(f"{total_h:.2f} h of log, {flagged} stretches flagged")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
