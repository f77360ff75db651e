"""Test inputs for the report: estimate-shaped Parquet tables and synthetic series.

The report consumes ``shearer estimate``'s Parquet table. Most tests do not need the
estimator itself: :func:`estimate_from_truth` writes the same table from the simulator's
truth forces plus coloured noise of the estimator's size (1-1.5 kN, 0.1 s correlation),
with the drum angles and face position the log's sensors measured. The detectors never
see the truth otherwise; only the scoring reads the log's ``shearer.truth`` metadata.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from scipy.signal import lfilter

from formats import LogReader

NAMES = ("F_nl", "F_nr", "F_xl", "F_xr", "F_yl", "F_yr", "T_cl", "T_cr")
#: Estimator-sized errors [N, N m]: with these, the per-revolution errors of the load
#: direction ratios (x, y of report.seam) and of the imbalance come out as
#: ``shearer estimate --design harmonic7-odd`` gave them on demo seed 2 (x 0.005-0.011,
#: y 0.010-0.016, imbalance 0.007-0.009 per revolution).
NOISE_SD = {"F_nl": 15e3, "F_nr": 15e3, "F_xl": 0.6e3, "F_xr": 1.0e3, "F_yl": 0.9e3,
            "F_yr": 1.4e3, "T_cl": 0.8e3, "T_cr": 0.8e3}
STEP_NS = 20_000_000


def estimate_from_truth(log: Path, out: Path, rng: np.random.Generator, *,
                        design: str = "truth-plus-noise") -> Path:
    """Write ``out`` (an estimate-shaped Parquet table) for ``log``."""
    with LogReader(log) as r:
        tf = r.read_columns("/truth/forces")
        cut = r.read_columns("/cutter", ["angle_left_rad", "angle_right_rad"])
        hl = r.read_columns("/haulage", ["face_position_m"])
    tt = np.asarray(tf.log_time_ns)

    def truth(name: str) -> np.ndarray:
        key = name if name in tf.data else name.lower()
        return np.asarray(tf[key], dtype=float)

    t0 = int(tt[0]) + 2 * STEP_NS
    n = int((int(tt[-1]) - t0) // STEP_NS) - 2
    t = t0 + STEP_NS * np.arange(n, dtype=np.int64)
    a = np.exp(-0.02 / 0.1)
    cols: dict[str, np.ndarray] = {"log_time_ns": t}
    for name in NAMES:
        # AR(1), unit variance: coloured like the smoother's errors
        noise = lfilter([np.sqrt(1.0 - a * a)], [1.0, -a], rng.standard_normal(n))
        cols[name] = np.interp(t, tt, truth(name)) + NOISE_SD[name] * noise
    for name in NAMES:
        cols[f"sigma_{name}"] = np.full(n, NOISE_SD[name])
    tc = np.asarray(cut.log_time_ns)
    for side, field in (("l", "angle_left_rad"), ("r", "angle_right_rad")):
        unwrapped = np.unwrap(np.asarray(cut[field]))
        cols[f"theta_d{side}"] = np.mod(np.interp(t, tc, unwrapped), 2 * np.pi)
    cols["face_position_m"] = np.interp(t, np.asarray(hl.log_time_ns),
                                        np.asarray(hl["face_position_m"]))
    cols["nis"] = np.ones(n)
    cols["rows"] = np.full(n, 10, dtype=np.int16)
    cols["gated"] = np.zeros(n, dtype=np.int32)
    cols["gap"] = np.zeros(n, dtype=bool)
    meta = {"schema_version": "1", "source_log": str(log), "design": design,
            "dt_s": "0.02", "t0_ns": str(t0)}
    table = pa.table(cols).replace_schema_metadata(
        {k.encode(): v.encode() for k, v in meta.items()})
    pq.write_table(table, out)
    return out


def complex_noise(rng: np.random.Generator, n: int, sd: float) -> np.ndarray:
    """Circular complex Gaussian noise with E|z|^2 = sd^2."""
    return (rng.standard_normal(n) + 1j * rng.standard_normal(n)) * sd / np.sqrt(2.0)
