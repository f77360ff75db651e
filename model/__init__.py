"""The shearer physics shared by the simulator, the estimator and the calibration.

- :mod:`model.params`: typed, frozen machine parameters from a versioned TOML file.
- :mod:`model.plant`: rigid-body dynamics, Eq. (1)-(13).
- :mod:`model.measurement`: measurement model, Eq. (20)-(32).
- :mod:`model.shaping`: shaping filters of the unknown forces, Eq. (17)-(19).
- :mod:`model.observability`: linearised augmented system and its observability rank.
"""

from __future__ import annotations

from .errors import ModelError, ParamsError
from .params import ShearerParams, load_params

__all__ = ["ModelError", "ParamsError", "ShearerParams", "load_params"]
