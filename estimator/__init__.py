"""Offline estimation of the eight unknown shearer forces (paper Sec. 3, 4, 6, 7).

An augmented-state extended Kalman filter whose shaping filters carry an internal model
of the forces (a step and sinusoids at drum orders), and a fixed-interval smoother.

- :mod:`estimator.problem`: sensor data arranged on the filter's step grid;
- :mod:`estimator.engine`: the compiled filter and smoother, bounded memory;
- :mod:`estimator.reference`: the same model through filterpy (reference engine);
- :mod:`estimator.noise`: measurement and process noise.
"""

from __future__ import annotations

from .engine import ChunkOutput, Engine
from .errors import (
    DamagedInputError,
    DivergedError,
    EstimatorError,
    InputDataError,
    MissingChannelError,
    NotAShearerLogError,
    TimeOrderError,
)
from .noise import DEFAULT_TUNING, EkfNoise
from .problem import GROUPS, Grid, Problem, build_problem

__all__ = [
    "DEFAULT_TUNING",
    "GROUPS",
    "ChunkOutput",
    "DamagedInputError",
    "DivergedError",
    "EkfNoise",
    "Engine",
    "EstimatorError",
    "Grid",
    "InputDataError",
    "MissingChannelError",
    "NotAShearerLogError",
    "Problem",
    "TimeOrderError",
    "build_problem",
]
