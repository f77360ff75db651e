r"""Noise model of the estimator: measurement noise from the sensor specification,
process noise of the shaping filters tuned once (see :data:`DEFAULT_TUNING`).

Tuning seeds (`plain-coal`): 1, then 1, 4, 5 and 6 for the harmonic-7 and offset-sine
designs. The
evaluation seeds (2, 3, 11, 12, 13 in ``tests/estimator/test_table2.py``) were never
tuned on.

What no tuning reached, on the harmonic-7 designs' worst force, the trailing (left)
drum's F_yl (measured on seeds 1-6 and 11-13):

- its content beyond drum order 15, 0.45-1.09 % of its mean
  (``benchmarks/order_floor.py``), mostly the vane picks' passing orders 34 and 36 and
  the ring picks' order 16: the trailing drum's picks enter the coal at the bench with
  nearly their full chip. No state of these designs is near those orders. The arm
  accelerometers see it (their band above 11.5 Hz is 99 % coherent with F_yl's there;
  the paper's accelerometer model matches them to 0.01 m/s^2 at 20-30 Hz against F_yl's
  0.07), but only as :math:`F_{yl}` against the cylinder moment, whose transducer
  noise (white to 50 Hz) is larger there than F_yl's lines. The residual now holds
  those lines as drum-locked states (``pick_lines``, :func:`model.lacing.pick_orders`):
  random walks that average the transducer's noise over many revolutions. Smoother
  worst on seeds 1, 4, 5, 6: 0.95 1.04 1.40 1.24 % -> 0.88 0.89 0.96 0.98 %.
- the rest, 230-250 N RMS before the retune on every seed (about F_yr's, in newtons),
  is set mostly by the cylinder moment transducer: with its noise 100 times lower
  (seed 5, a diagnostic simulation) F_yl falls from 1.46 % to 1.17 %, and with the
  drive torque's also lower to 1.09 %, the floor. F_yl's mean is small (19-32 kN
  against F_yr's 39-48 kN), which makes both large in percent. That share is below
  5 Hz (with the transducer's noise at 20 N m the error there falls 0.89 -> 0.57 %,
  above 10 Hz not at all), where the true moment has its content (7.7 kN m at
  0.5-2 Hz, 5.6 at 2-5 Hz): no model of the moment's smoothness removes it.

What is left of F_yl's error is broadband, not drum-locked: on fresh seed 202, whose
F_yl mean is only 16.7 kN, it was 1.25 % (209 N, no more in newtons than on other
seeds), in the bands 0-0.1, 0.1-0.4, 0.4-1.1, 1.1-1.9, 1.9-5 and 5-25 Hz 0.23, 0.43,
0.64, 0.58, 0.63 and 0.43 % (the drum turns at 0.74 Hz). Below about 1 Hz a drum's
cutting loads fluctuate together, as one scaling of their levels (see
:data:`STEP_COMMON`); with the F_y and T_c steps sharing that common mode those bands
went to 0.22, 0.36, 0.50, 0.54, 0.61 and 0.42 % (1.25 -> 1.13 %, 209 -> 189 N).
Carrying the common mode into the drum orders 2 and 4 as well (their coefficients
scaling with the steps, helper acc5, not kept) made the
tuning seeds' worst 0.01-0.07 % higher: the harmonics' extra walk costs more than the
shared scale gains.

The same transducer sets F_yl's mean error over a log: the mean of its white noise
over the 97 s steady span of a 120 s `plain-coal` log (sd 20 N m, 9 N of F_yl, 0.03-0.05 %
of its mean) goes into F_yl through the arm's moment balance, alike in every design
(seed 13: +54 N m, F_yl -0.10 %; with that noise x0.01, +0.008 %; helper acc4, a
diagnostic simulation, not tuned on). It is not a model term: with all sensor noise x0.01
every force's mean error is 0.000 % (seed 203). Hence the scenario's 600 s: its 575 s
span brings that sd to 8 N m, 4 N of F_yl.

The arm angle sensor does not lower that transducer's share at its specified noise
(1.745e-4 rad a sample): as a spring the cylinder's moment follows from the angle to
:math:`K_h\sigma_\beta` = 4.1 kN m a sample (4.8 with the damper's rate term), worse
than the transducer's 2 kN m. Fused with it (the ranging cylinder about a slowly
walking lock angle, tried on branch acc2 and reverted) it made the tuning seeds' worst
smoother RMSE 1.9-2.2 % instead of 0.95-1.41 %, and at best (any lock density) it equals
the transducer alone. The best any fusion could give, inverse-variance weighting to
1.85 kN m a sample, was simulated on seed 5: F_yl 1.40 -> 1.38 %.

Tried before the pick lines and not kept (helper acc3, not committed; seed 5, smoother
F_yl, 1.40 % before):

- a broadband residual state per force instead of (or beside) ``force_residual``: a
  first-order Gauss-Markov sequence on the step grid (correlation 5-40 ms, sd 150-1125
  N, on F_yl or all forces): 1.36-2.3 %; the best, a negative step-to-step correlation
  (-0.6 to -0.8: the 50 Hz grid's image of orders 34 and 36), 1.36 % on seed 5 but
  0.97 (was 0.95) on seed 1 and no gain on fresh seeds. With the transducer's noise at
  20 N m the same state gave 1.22 -> 1.03 %: the noise, not the state, was the limit;
- the cylinder moments as integrated random walks (moment and rate states, the
  transducer as their measurement, the moment's rate ramping within a step), rate
  densities 3e5-1e8 N m/s/sqrt(s): 1.43-1.9 % (1e8 diverges); with the residual state
  1.32-1.38 % on seed 5 but 1.27-1.31 (was 1.24) on seed 6. A walk smooth enough to
  drop the transducer's noise above 10 Hz lags the moment's 2-5 Hz content.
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
#: trails depends on the cutting direction). Chosen on the tuning seeds 1, 4, 5 and 6
#: (harmonic7, smoother worst): none 0.95 1.04 1.40 1.24 %; F_yl 0.88 0.89 0.96 0.98 %;
#: F_yl, F_yr the same (F_yr 0.55 -> 0.48 % on seed 1); F_yl, F_xl, T_cl or all six
#: cutting loads the same worst (T_cl 0.91 -> 0.65 % on seed 5) for 12-30 more states.
#: ``pick_density`` 3-30 N/sqrt(s): 0.96-0.99 % on seed 6, flat.
PICK_LINES = (False,) * 4 + (True, True) + (False,) * 2

#: The harmonic-7 designs' common mode of each drum's F_y and T_c steps
#: (:attr:`EkfNoise.step_common`; helper acc5). In the simulated forces the drum's slow
#: content off its orders (0.05-0.6 Hz) is one scaling of its levels: the first
#: principal component of (F_x, F_y, T_c), each in % of its mean, holds 84-98 % of the
#: variance and lies within 4 deg of the levels' direction (seeds 1, 5, 202, both
#: drums); F_y against T_c correlates -0.93 to -0.99 there and up to 1.2 Hz. Chosen on
#: the tuning seeds 1, 4, 5 and 6 (harmonic7, smoother worst; F_yl): 0 -> 0.885 0.890
#: 0.960 0.978 % (0.88 0.89 0.96 0.98); 0.5: 0.864 0.873 0.955 0.962; 0.8: 0.845 0.856
#: 0.951 0.945; 0.95: 0.829 0.839 0.953 0.927 (0.83 0.84 0.91 0.93; seed 5's worst is
#: then F_xr, 0.95 %, untouched); 0.98-0.99 the same within 0.01. The F_y and T_c steps'
#: density x0.7 or x1.4 with it: no better, x2 worse. Fresh seeds 200-211 (not tuned on)
#: 1.07 1.06 1.25 0.89 1.05 1.01 0.89 1.00 1.05 1.12 0.96 1.03 % -> 1.00 0.99 1.13 0.86
#: 0.99 0.94 0.85 0.94 0.97 1.06 0.91 0.95 %.
STEP_COMMON = 0.95

#: Per design, tuned once with ``benchmarks/tune_noise.py`` on `plain-coal` seed 1 (the
#: harmonic-7 designs' cutting loads and offset-sine then on seeds 1, 4, 5 and 6; never
#: on an evaluation seed). A design whose internal model misses part of the forces needs
#: random walks fast enough to follow that part: the step design's steps must follow the
#: drum harmonics.
TUNING: dict[str, EkfNoise] = {
    # the steps alone must follow the drum harmonics (40 % ripple at 9.3 rad/s and up)
    "step": EkfNoise(step_density=(1e5,) * 8, harmonic_density=(1e2,) * 8,
                     pick_lines=PICK_LINES),
    # seed 1, grid steps 1e4-1e5 x sine 1e3-1e4 x residual x0.5-1: 1e4 x 1e4 gives the
    # smoother's worst 1.91 % (3e4 x 3e3: 2.40 %) with the smoother below the filter by at
    # least 0.09 % on every force (3e4 x 3e3: 0.003 %). That failed on the other tuning
    # seeds: on seed 5 F_xr's bias 0.117 %, on seed 4 F_xl's smoother 0.016 % above the
    # filter. Retuned on seeds 1, 4, 5 and 6 together (helper acc4; worst over the four
    # of |bias|, smoother margin below the filter, RMSE margins step - offset-sine and
    # offset-sine - harmonic7 on the cutting loads, filter and smoother):
    # - cutting steps 3e3-3e4 x sines 3e3-3e4 (normal 1e4 x 1e4): only 1e4 x 1e4 passes
    #   step >= offset-sine at all (+0.036 %); faster sines put the smoother above the
    #   filter (-0.09 %), slower ones the sine above the step (-0.23 to -2.2 %);
    # - normal forces' steps 3e3-3e4 x sines 3e3-3e4: bias 0.116-0.118 % on every row;
    #   normal steps 3e4 lift the smoother margin to +0.065 % (3e3 with sines 3e3:
    #   -0.57 %);
    # - force_residual x0.25-x2 of the default: the bias follows it (x2: 0.14-0.16 %,
    #   x0.5: 0.093-0.097 %, x0.25: 0.082-0.086 %), the step margin falls below x0.35;
    # - cutting steps 5e3-7e3 x residual x0.25-0.35 x residual_time 0.005-0.02 s x plant
    #   1e-3-3e-3 (normal steps 3e4, sines 1e4): plant 3e-3 takes 0.006 % off the bias.
    # Chosen cutting steps 5e3, normal 3e4, sines 1e4, residual x0.35, 0.02 s, plant
    # 3e-3: bias 0.078 % (F_xr, seed 5), smoother below the filter by 0.069 %, step -
    # offset-sine 0.159 %, offset-sine - harmonic7 0.365 %, smoother worst 2.13 %
    # (before: 0.117, -0.016, 0.036, 0.385, 2.13). Fresh seeds 200-205 (not tuned on):
    # bias 0.050-0.094 % (the F_yl every design shares on 203), margins 0.066, 0.155 and
    # 0.343 %.
    "offset-sine": EkfNoise(step_density=(3e4, 3e4) + (5e3,) * 6,
                            harmonic_density=(1e4,) * 8,
                            force_residual=(1.4e3, 1.4e3) + (5.25e2,) * 6,
                            residual_time=0.02, plant_accel_density=3e-3,
                            pick_lines=PICK_LINES),
    # plain-coal seed 1, smoother worst / mean RMSE (benchmarks/tune_noise.py):
    # - steps of the cutting loads 5e2-1e5 x harmonics 1e1-3e3: 1.13 / 0.67 % at
    #   2e3 x 1e2 (the earlier 1e4 x 1e2: 1.70 / 0.96 %). Faster steps chase the
    #   chip-by-chip scatter the strains cannot resolve; slower ones lag the drift.
    # - force_residual x0.25-x0.5 of the default (which was 2-5x the simulated forces'
    #   scatter beyond the 7th harmonic), residual_time 0.005-0.05 s, plant 1e-3-1e-2:
    #   1.05 / 0.62 % at x0.5, 0.02 s, 3e-3 (the x0.25 row: 1.08 / 0.65 %).
    # - harmonic roll-off 0.5-2 with harmonics 5e1-4e2: 0.98-1.16 %; 1.00 / 0.59 % at
    #   1 with 2e2 (0.99 % at 1 with 1e2, 0.98 % at 1.5: a plateau).
    # - then on seeds 1, 4, 5 and 6 together (the single-seed optimum was flat), smoother
    #   worst per seed: 1.00 1.07 1.46 1.31 % before; cutting steps 7e2-4e3 x residual
    #   x1-3 x harmonics 1e2-4e2 x roll-off 1-2 x residual_time 0.01-0.04 s: a plateau
    #   at 0.95-0.97 1.04-1.06 1.40-1.43 1.24-1.27; chosen 1.4e3, residual 1.125e3, roll-off
    #   1.5: 0.95 1.05 1.41 1.25 (mean 0.61 %). F_yl is the worst on every seed, and most
    #   of what is left is no tuning's: see the module docstring.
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
#: the harmonic-7 tuning they were validated with, seed 1's alone: the retune above on
#: seeds 1, 4, 5 and 6 served Table 2, with the arm strains in.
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
