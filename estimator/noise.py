r"""Noise model of the estimator: measurement noise from the sensor specification,
process noise of the shaping filters tuned once (see :data:`DEFAULT_TUNING`).

The process noise was tuned on `plain-coal` logs that the Table 2 test does not judge
(``tests/estimator/test_table2.py`` names both sets; ``docs/tuning.md`` records what
was tried, on which logs, and what it gave).

What sets the worst force's error, the trailing (left) drum's F_yl, in the harmonic-7
designs:

- its content beyond drum order 15: the picks' passing orders (16, 34 and 36 for the
  built-in drum), since the trailing drum's picks enter the coal at the bench with
  nearly their full chip. The residual holds those lines as drum-locked random walks
  (``pick_lines``, :func:`model.lacing.pick_orders`) that average the cylinder-moment
  transducer's noise over many revolutions;
- below about 5 Hz, the cylinder moment transducer's noise, which reaches F_yl through
  the arm's moment balance. No model of the moment's smoothness removes it: the true
  moment has its content in the same band. The mean of that noise over a log is also
  F_yl's mean-error floor, alike in every design;
- below about 1 Hz, a drum's cutting loads fluctuating together as one scaling of their
  levels, which :data:`STEP_COMMON` carries as a common mode of the F_y and T_c steps.

The arm angle sensor does not lower the transducer's share: as a spring the cylinder's
moment follows from the angle only to :math:`K_h\sigma_\beta` (about 4 kN m a sample),
worse than the transducer itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from model.params import ShearerParams
from model.plant import FORCE_NAMES

__all__ = ["CALIBRATION_TUNING", "DEFAULT_TUNING", "TUNING", "EkfNoise", "kind_sd", "tuning_for"]


@dataclass(frozen=True, slots=True)
class EkfNoise:
    r"""Process-noise densities of the shaping filters and the plant.

    Attributes
    ----------
    step_density : per force, random-walk density of the step state [N/sqrt(s)] (N m for
        torques). :math:`q = \sigma^2` per second.
    harmonic_density : per force, random-walk density of each Fourier coefficient of
        the lacing's base drum order 2 (and of order 1).
    harmonic_rolloff : the coefficient of drum order ``k > 2`` walks with density
        ``harmonic_density * (2 / k) ** harmonic_rolloff``: the drum orders' amplitudes,
        and so their drift, fall with the order (about as 1/k in the simulated forces).
    plant_accel_density : density of unmodelled generalised accelerations
        [m/s^2/sqrt(Hz) for translation, rad/s^2/sqrt(Hz) for rotation], covering the
        paper model's omissions (the haulage masses' velocity terms).
    force_residual : per force, standard deviation of its broadband part (chip
        breakage, pick impacts) that no shaping filter holds [N, N m]. It reaches the
        strains and accelerometers directly (extra measurement noise) and the velocities
        through the dynamics (process noise, white over ``residual_time``).
    residual_time : correlation time of that broadband part [s].
    pick_lines : per force, whether its residual holds the drum's pick lines: Fourier
        coefficients at the orders where the picks pass one by one
        (:func:`model.lacing.pick_orders`: 16, 34 and 36 for the built-in drum), phase-
        locked to its drum like the design's harmonics. A model of the residual, common
        to every design (the designs' internal models, steps and lacing harmonics, stay
        as they are), for the forces whose chips start full at each pick.
    pick_density : random-walk density of each pick line's coefficients [N/sqrt(s)].
    step_common : share of each drum's cutting-load step walks (F_y and T_c:
        ``estimator.engine.COMMON_LOADS``; F_x is left out) that moves them together, in
        proportion to their current levels (the hardness and the chip scale every pick's
        force of a drum alike); 0 leaves them independent.
        The block's trace stays that of ``step_density`` (``estimator._kernels``,
        :func:`common_step_noise`).
    gate_probability : a channel group's update is rejected when its NIS exceeds the
        chi-square quantile of this tail probability ...
    max_gated : ... unless it was rejected in each of the last ``max_gated`` steps: a
        run that long means the model, not the sample, is off, and the update is taken.
    """

    step_density: tuple[float, ...]
    harmonic_density: tuple[float, ...]
    harmonic_rolloff: float = 0.0
    force_residual: tuple[float, ...] = (4e3, 4e3, 1.5e3, 1.5e3, 1.5e3, 1.5e3, 1.5e3, 1.5e3)
    plant_accel_density: float = 1e-3
    residual_time: float = 0.005
    pick_lines: tuple[bool, ...] = (False,) * 8
    pick_density: float = 10.0
    step_common: float = 0.0
    gate_probability: float = 1e-9
    max_gated: int = 5

    def __post_init__(self) -> None:
        for name in ("step_density", "harmonic_density"):
            v = getattr(self, name)
            if len(v) != len(FORCE_NAMES) or any(not (x > 0 and math.isfinite(x)) for x in v):
                raise ValueError(f"EkfNoise.{name} needs {len(FORCE_NAMES)} positive values")
        if len(self.force_residual) != len(FORCE_NAMES) or min(self.force_residual) < 0:
            raise ValueError(f"EkfNoise.force_residual needs {len(FORCE_NAMES)} values >= 0")
        if len(self.pick_lines) != len(FORCE_NAMES):
            raise ValueError(f"EkfNoise.pick_lines needs {len(FORCE_NAMES)} values")
        if not (self.pick_density > 0 and math.isfinite(self.pick_density)):
            raise ValueError("EkfNoise.pick_density must be positive")
        if not (0.0 <= self.step_common < 1.0):
            raise ValueError("EkfNoise.step_common must lie in [0, 1)")
        if not (0.0 <= self.harmonic_rolloff <= 4.0):
            raise ValueError("EkfNoise.harmonic_rolloff must lie in [0, 4]")
        if self.max_gated < 0:
            raise ValueError("EkfNoise.max_gated must be >= 0")
        if not 0 < self.gate_probability < 0.5:
            raise ValueError("EkfNoise.gate_probability must lie in (0, 0.5)")


DEFAULT_TUNING = EkfNoise(
    step_density=(2.0e3, 2.0e3, 1.0e3, 1.0e3, 1.0e3, 1.0e3, 1.0e3, 1.0e3),
    harmonic_density=(1.0e3, 1.0e3, 5.0e2, 5.0e2, 5.0e2, 5.0e2, 5.0e2, 5.0e2),
)

#: The forces whose residual holds the drum's pick lines in the Table 2 designs: both
#: drums' vertical forces F_yl, F_yr (the trailing drum's carries them, and which drum
#: trails depends on the cutting direction; docs/tuning.md has the comparison).
PICK_LINES = (False,) * 4 + (True, True) + (False,) * 2

#: The harmonic-7 designs' common mode of each drum's F_y and T_c steps
#: (:attr:`EkfNoise.step_common`). In the simulated forces the drum's slow content off
#: its orders (0.05-0.6 Hz) is one scaling of its levels: the first principal component
#: of (F_x, F_y, T_c), in % of their means, lies along the levels' direction and holds
#: most of the variance. 0.95 is where the worst F_yl stops improving (docs/tuning.md).
STEP_COMMON = 0.95

#: Per design, tuned once with ``benchmarks/tune_noise.py`` on `plain-coal` logs that
#: the Table 2 test does not judge (docs/tuning.md: the logs, the grids searched, the
#: results). A design whose internal model misses part of the forces needs random walks
#: fast enough to follow that part: the step design's steps must follow the drum
#: harmonics.
TUNING: dict[str, EkfNoise] = {
    # the steps alone must follow the drum harmonics (40 % ripple at 9.3 rad/s and up)
    "step": EkfNoise(step_density=(1e5,) * 8, harmonic_density=(1e2,) * 8,
                     pick_lines=PICK_LINES),
    # the sines and steps at the only grid point that keeps step >= offset-sine and
    # the smoother below the filter (docs/tuning.md)
    "offset-sine": EkfNoise(step_density=(3e4, 3e4) + (5e3,) * 6,
                            harmonic_density=(1e4,) * 8,
                            force_residual=(1.4e3, 1.4e3) + (5.25e2,) * 6,
                            residual_time=0.02, plant_accel_density=3e-3,
                            pick_lines=PICK_LINES),
    # slow steps (faster ones chase the chip scatter the strains cannot resolve), a
    # harmonic roll-off of 1.5 on a plateau of 1-2 (docs/tuning.md)
    "harmonic7": EkfNoise(step_density=(1e4, 1e4) + (1.4e3,) * 6,
                          harmonic_density=(2e2,) * 8, harmonic_rolloff=1.5,
                          force_residual=(2e3, 2e3) + (1.125e3,) * 6, residual_time=0.02,
                          plant_accel_density=3e-3, pick_lines=PICK_LINES,
                          step_common=STEP_COMMON),
    # step-only normal forces must follow the skids' share of the drum ripple (normal
    # steps 3e4-3e5 all give worst 1.13 %, mean 0.77-0.78 % with cutting steps 2e3 and
    # the earlier residual and harmonics)
    "harmonic7-step-normal": EkfNoise(step_density=(1e5, 1e5) + (1.4e3,) * 6,
                                      harmonic_density=(2e2,) * 8, harmonic_rolloff=1.5,
                                      force_residual=(2e3, 2e3) + (1.125e3,) * 6,
                                      residual_time=0.02, plant_accel_density=3e-3,
                                      pick_lines=PICK_LINES, step_common=STEP_COMMON),
    "harmonic7-odd": EkfNoise(step_density=(1e5, 1e5) + (1e4,) * 6,
                              harmonic_density=(1e2,) * 8),
}

#: The calibration's estimator runs (arm strains left out, ``calibrate.procedure``) keep
#: the harmonic-7 tuning they were validated with; the later retune of ``TUNING``
#: served Table 2, with the arm strains in (docs/tuning.md).
CALIBRATION_TUNING: dict[str, EkfNoise] = {
    "harmonic7": EkfNoise(step_density=(1e4, 1e4) + (2e3,) * 6,
                          harmonic_density=(2e2,) * 8, harmonic_rolloff=1.0,
                          force_residual=(2e3, 2e3) + (7.5e2,) * 6, residual_time=0.02,
                          plant_accel_density=3e-3),
}


def tuning_for(design: str) -> EkfNoise:
    """The tuned process noise of a design (DEFAULT_TUNING where none was tuned)."""
    return TUNING.get(design, DEFAULT_TUNING)


def kind_sd(params: ShearerParams) -> np.ndarray:
    """Standard deviation of one sample of each measurement kind (MEASUREMENT_NAMES order).

    Strain rows are in strain (not microstrain) units.
    """
    s = params.sensors
    return np.array([
        s.haulage_speed_sd, s.ins_velocity_sd, s.gyro_sd, s.gyro_sd, s.gyro_sd,
        s.drum_speed_sd, s.drum_speed_sd,
        s.strain_sd * 1e-6, s.strain_sd * 1e-6, s.strain_sd * 1e-6,
        s.accel_sd, s.accel_sd, s.accel_sd, s.accel_sd,
        s.accel_sd, s.accel_sd, s.accel_sd, s.accel_sd,
    ])
