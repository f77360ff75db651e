"""The estimate of a log does not depend on the BLAS kernel it is computed under.

OpenBLAS picks a kernel per processor (or as ``OPENBLAS_CORETYPE`` says); kernels sum a
product's terms in different orders, so results differ by rounding. The estimator keeps
its covariance symmetric by construction and its filter forgets rounding as it forgets
its start, so the estimates of one log under different kernels agree far below any
physical meaning: to 1e-9 of each force's scale (forces) and 1e-9 relative (sigmas). In
the first second the smoother's variance is the wide prior's less what the data remove,
a difference that keeps fewer digits: 1e-5 there. Measured on x86-64 (default, Haswell,
Sandybridge, Prescott): forces within 7e-13, sigmas within 1e-6 in the first 0.2 s,
8e-10 to 1 s and 4e-13 after.
Each kernel runs in its own process, as the variable is read when OpenBLAS loads.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from model.params import ShearerParams
from tests.estimator.logs import write_log
from tests.estimator.synthetic import generate

REPO = Path(__file__).resolve().parents[2]
#: Forces to 1e-9 of each force's largest magnitude, sigmas to 1e-9 relative: rounding
#: differences (1e-16 per operation) stay near 1e-13 through the contracting filter,
#: and a physical difference (one gated sample, a changed model) is above 1e-6.
TOL = 1e-9
#: Steps of the start-up (1 s) where the sigmas are compared to ``TOL_START``.
START = 50
TOL_START = 1e-5
FORCES = ("F_nl", "F_nr", "F_xl", "F_xr", "F_yl", "F_yr", "T_cl", "T_cr")

_RUN = """
import json, sys
from pathlib import Path
from threadpoolctl import threadpool_info
from estimator.pipeline import EstimateOptions, estimate_log
from model.params import load_params
estimate_log(Path(sys.argv[1]), Path(sys.argv[2]), load_params(),
             EstimateOptions(design="harmonic7", smoother=True), overwrite=True)
print(json.dumps(sorted({(i.get("internal_api"), i.get("architecture"))
                         for i in threadpool_info() if i.get("user_api") == "blas"})))
"""

#: (name, environment changes): numpy's own dispatch, and three kernels forced in turn
#: (the names are x86-64 OpenBLAS kernels; on another processor OpenBLAS ignores them),
#: with one and two BLAS threads allowed.
KERNELS = (
    ("default", {"OPENBLAS_CORETYPE": None, "OPENBLAS_L2_SIZE": None}),
    ("haswell", {"OPENBLAS_CORETYPE": "Haswell", "OPENBLAS_L2_SIZE": "512"}),
    ("sandybridge", {"OPENBLAS_CORETYPE": "Sandybridge"}),
    ("prescott-2-threads", {"OPENBLAS_CORETYPE": "Prescott", "OPENBLAS_NUM_THREADS": "2"}),
)


def _estimate(log: Path, prefix: Path, changes: dict[str, str | None]) -> list[list[str]]:
    env = dict(os.environ)
    for k, v in changes.items():
        if v is None:
            env.pop(k, None)
        else:
            env[k] = v
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    res = subprocess.run([sys.executable, "-c", _RUN, str(log), str(prefix)], env=env,
                         capture_output=True, text=True, timeout=300, check=False)
    assert res.returncode == 0, res.stderr[-2000:]
    kernels: list[list[str]] = json.loads(res.stdout.strip().splitlines()[-1])
    return kernels


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory, params: ShearerParams) -> Path:
    span, truth = generate(params, 12.0, 3)
    return write_log(tmp_path_factory.mktemp("blas") / "synthetic.mcap", span, truth=truth)


def test_estimates_agree_across_blas_kernels(tmp_path: Path, log: Path) -> None:
    tables, seen = {}, set()
    for name, changes in KERNELS:
        kernels = _estimate(log, tmp_path / name, changes)
        seen.update(tuple(k) for k in kernels)
        tables[name] = pq.read_table(tmp_path / f"{name}.parquet").to_pandas()
    ref = tables["default"]
    assert len(ref) > 500
    for name, t in tables.items():
        assert len(t) == len(ref), name
        for f in FORCES:
            scale = np.abs(ref[f]).max()
            dev = np.abs(t[f] - ref[f]).max() / scale
            assert dev <= TOL, (name, f, dev)
            s, s0 = t[f"sigma_{f}"].to_numpy(), ref[f"sigma_{f}"].to_numpy()
            rel = np.abs(s - s0) / s0
            assert rel[:START].max() <= TOL_START, (name, f, rel[:START].max())
            assert rel[START:].max() <= TOL, (name, f, rel[START:].max())
        assert np.array_equal(t["rows"], ref["rows"]), name
        assert np.array_equal(t["gated"], ref["gated"]), name
    # On x86-64 the forced kernels are really different ones (else this compared nothing)
    if os.uname().machine == "x86_64":
        assert len({arch for _, arch in seen}) >= 2, seen
