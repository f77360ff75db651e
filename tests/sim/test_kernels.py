"""The compiled kernels equal their plain NumPy twin (style.md #14)."""

from __future__ import annotations

import types
from typing import Any

import numpy as np

from model import cutting, measurement, plant
from model.params import ShearerParams
from sim import _kernels as kern
from sim import build_scenario
from tests.conftest import assert_close
from tests.sim.conftest import SEED, record

_SIM_KERNELS = ("spd_solve", "grid_index", "grid_interp", "drum_centres", "arm_command",
                "cut_drum", "derivative", "integrate_block")
#: model kernels that call each other (rebuilt on the twin's globals like the sim's)
_CUTTING_KERNELS = ("ramp_integral", "bench_chip")
_MODEL_KERNELS = {"mass_matrix": plant, "rhs": plant, "accel_map": measurement,
                  "h_eps_jacobians": measurement}


def numpy_twin() -> Any:
    """``integrate_block`` with every compiled call replaced by its ``py_func``."""
    glb: dict[str, Any] = dict(kern.integrate_block.py_func.__globals__)
    for name, module in _MODEL_KERNELS.items():
        glb[name] = getattr(module, name).py_func
    for module, names in ((cutting, _CUTTING_KERNELS), (kern, _SIM_KERNELS)):
        for name in names:
            fn = getattr(module, name).py_func
            glb[name] = types.FunctionType(fn.__code__, glb, name, fn.__defaults__,
                                           fn.__closure__)
    return glb["integrate_block"]


def test_integrate_block_matches_numpy_twin_while_cutting(sim_params: ShearerParams) -> None:
    """0.25 s of cutting (from 30 s into plain-coal) both ways: equal to 1e-9 relative."""
    scenario = build_scenario("plain-coal", sim_params, SEED, 30.25)
    last: dict[str, Any] = {}

    def capture(*args: Any) -> None:
        final = args[1] + args[2] == round(scenario.duration_s / 1e-3)
        if final:   # keep the inputs of the last block (30.0-30.25 s)
            last["args"] = [a.copy() if isinstance(a, np.ndarray) else a for a in args]
        kern.integrate_block(*args)
        if final:
            last["z"], last["rec"] = args[0].copy(), args[-1].copy()

    record(scenario, sim_params, kernel=capture)
    twin_args = last["args"]
    numpy_twin()(*twin_args)
    z_c, rec_c = last["z"], last["rec"]
    assert_close(twin_args[0], z_c, rtol=1e-9, atol=1e-9)
    assert_close(twin_args[-1], rec_c, rtol=1e-9, atol=1e-6)
    assert np.abs(rec_c[:, kern.REC_NAMES.index("T_cr")]).min() > 1e3   # really cutting
