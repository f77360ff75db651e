"""What no harmonic-7 estimate can hold: the simulated forces' content beyond drum order 15.

Usage (from the repository root)::

    shearer simulate --scenario plain-coal --seed 13 -o /tmp/pc13.mcap --force --quiet
    python benchmarks/order_floor.py /tmp/pc13.mcap [more logs ...]

The harmonic-7 designs' states are a step and drum orders 2, 4, ..., 14 whose Fourier
coefficients walk slowly, so their estimate of a force holds nothing near orders 16 and
up: the RMSE of any such estimate is at least the force's RMS content there. This script
resamples each ``/truth/forces`` channel uniformly in its drum's angle over the steady
span (40 s after the start to 2 s before the end), and prints that content as % of the
force's mean, with the strongest lines. In plain coal the trailing (left) drum's F_yl
carries 0.45-1.1 % of its mean there, at the ring picks' order 16 (and 32, 48) and the
vane picks' passing orders 34 and 36 (14 vane lines over a 2.5 rad wrap: 35.2 picks
a revolution): the trailing drum's picks enter the coal at the leading drum's bench with
nearly their full chip, one by one, while the leading drum's chips grow from zero.
"""

from __future__ import annotations

import sys

import numpy as np

from formats import LogReader
from model.plant import FORCE_NAMES

#: Samples a revolution of the angle-domain resampling (the truth is at 200 Hz, about
#: 270 samples a revolution at 4.65 rad/s).
PER_REV = 256
FIRST_ORDER_BEYOND = 15.5


def order_content(y: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Power per drum order of ``y`` over whole revolutions of the unwrapped ``theta``.

    Returns ``(orders, power)``: ``power`` sums to the variance of ``y`` (in angle).
    """
    a = np.abs(theta - theta[0])
    n_rev = int(a[-1] / (2 * np.pi))
    grid = np.arange(n_rev * PER_REV) * 2 * np.pi / PER_REV
    yg = np.interp(grid, a, y)
    spec = np.fft.rfft(yg - yg.mean()) / yg.size
    power = 2 * np.abs(spec) ** 2
    return np.arange(spec.size) / n_rev, power


def main() -> None:
    for log in sys.argv[1:]:
        with LogReader(log) as reader:
            cols = reader.read_columns("/truth/forces", [f.lower() for f in FORCE_NAMES]
                                       + ["theta_dl", "theta_dr"])
        t = np.asarray(cols.log_time_ns) * 1e-9
        steady = (t > t[0] + 40.0) & (t < t[-1] - 2.0)
        print(log)
        for name in FORCE_NAMES:
            y = np.asarray(cols[name.lower()])[steady]
            theta = np.unwrap(np.asarray(cols["theta_dl" if name.endswith("l") else
                                              "theta_dr"]))[steady]
            orders, power = order_content(y, theta)
            mean = abs(y.mean())
            beyond = orders > FIRST_ORDER_BEYOND
            per_order = np.bincount(np.rint(orders[beyond]).astype(np.int64),
                                    weights=power[beyond])
            lines = sorted(((p, o) for o, p in enumerate(per_order) if p > 0),
                           reverse=True)[:4]
            print(f"  {name:5s} mean {y.mean() / 1e3:8.1f} k  beyond order 15: "
                  f"{100 * np.sqrt(power[beyond].sum()) / mean:5.2f} %   lines: "
                  + ", ".join(f"{o}: {100 * np.sqrt(p) / mean:.2f} %" for p, o in lines))


if __name__ == "__main__":
    main()
