"""Tune the shaping filters' process noise once, on the tuning seed (never an evaluation seed).

Usage (from the repository root)::

    shearer simulate --scenario plain-coal --duration 120 --seed 1 -o /tmp/tune.mcap --force --quiet
    python benchmarks/tune_noise.py /tmp/tune.mcap harmonic7

For a design it runs the filter and the smoother over a small grid of random-walk
densities (steps and harmonics of the cutting loads and of the normal forces) with the
log's true strain gains (the calibration is a separate question), and prints the mean
and worst RMSE (% of the fiducial mean) over the steady state of `shearer evaluate`.
The chosen values are in ``estimator/noise.py`` (TUNING) with the numbers they gave, on
the 120 s log the scenario's default was then (it is 600 s now; the tuning stands).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import sys

import numpy as np

from estimator.evaluate import _truth, steady_mask
from estimator.noise import tuning_for
from estimator.pipeline import EstimateOptions, run_engine
from formats import LogReader
from model.params import load_params


def main() -> None:
    log, design = sys.argv[1], sys.argv[2]
    params = load_params()
    with LogReader(log) as reader:
        g = json.loads(reader.metadata["shearer.truth"]["strain_gains"])
        gains = (g["K_eps_c"], g["K_eps_l"], g["K_eps_r"])
        base = tuning_for(design)
        grid = {
            "step_cut": [1e3, 3e3, 1e4, 3e4],
            "step_norm": [2e3, 1e4, 5e4],
            "harm": [1e2, 5e2, 2e3],
        }
        mask = truth = None
        rows = []
        for sc, sn, hm in itertools.product(*grid.values()):
            noise = dataclasses.replace(
                base, step_density=(sn, sn) + (sc,) * 6, harmonic_density=(hm, hm) + (hm,) * 6)
            opts = EstimateOptions(design=design, smoother=True, strain_gains=gains, noise=noise)
            try:
                run = run_engine(reader, params, opts)
            except Exception as err:  # a diverging setting is a result too
                print(f"{sc:8.0e} {sn:8.0e} {hm:8.0e}  failed: {err}")
                continue
            t_ns = run.grid.time_ns(np.arange(run.grid.n_steps))
            if mask is None:
                mask = steady_mask(reader, t_ns)
                truth = _truth(reader, t_ns)
            out = []
            for outs in (run.filtered, run.smoothed):
                est = np.concatenate([o.forces for o in outs])
                err = est[mask] - truth[mask]
                rmse = 100 * np.sqrt((err ** 2).mean(0)) / np.abs(truth[mask].mean(0))
                out.append(rmse)
            rows.append((sc, sn, hm, out[0], out[1]))
            print(f"{sc:8.0e} {sn:8.0e} {hm:8.0e}  filter mean {out[0].mean():5.2f} "
                  f"worst {out[0].max():5.2f}  smoother mean {out[1].mean():5.2f} "
                  f"worst {out[1].max():5.2f}", flush=True)
        best = min(rows, key=lambda r: r[4].mean())
        print("best (smoother mean):", best[:3], np.round(best[4], 2))


if __name__ == "__main__":
    main()
