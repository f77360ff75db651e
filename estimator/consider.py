r"""What the estimator does not know about the machine: the consider covariance.

The parameter file gives each physical parameter and each transducer as a catalogue
figure with a tolerance (:meth:`model.params.ShearerParams.parameter_tolerances`,
:meth:`~model.params.ShearerParams.transducer_tolerances`). The estimator uses the
catalogue figure; the machine's true value differs by an unknown constant ``delta_i``
of standard deviation ``sigma_i``. To first order each such error moves the estimated
forces by :math:`S_i(t)\,\delta_i`, with :math:`S_i = \partial \hat y / \partial p_i` the
sensitivity of the estimate to the value the estimator assumes, so the forces carry an
error the filter's own covariance does not hold, of covariance

.. math::
    C(t) = \sum_i S_i(t)\, \sigma_i^2\, S_i(t)^T

(the consider covariance of a Schmidt-Kalman filter whose consider parameters are never
updated; Bierman, *Factorization Methods for Discrete Sequential Estimation*, 1977,
ch. VIII; Simon, *Optimal State Estimation*, 2006, Sec. 7.5). The reported sigma of each
force is :math:`\sqrt{\sigma_{filter}^2 + C_{jj}}`.

:math:`S_i \sigma_i` is computed by finite differences: the estimate's own design runs
as a causal filter once with the catalogue figures and once with each item moved by its
sigma (a parameter through the model, a transducer's gain or zero through its logged
samples), and the forces are differenced. The estimates are close to static balances
(plant Eq. (1)-(13), measurements Eq. (20)-(32)), so a constant error acts on the
forces' levels and the causal filter's difference is the smoother's too. A lower-order
proxy does not serve: the step design, or the same design on a coarser step, moves
differently (a chassis strain zero moves the step design's F_yl three times as much).
The cost is one causal filter per item (some 55), which is why ``consider`` is asked
for, not the default; a Schmidt-Kalman cross-covariance carried inside the filter
(O(n m) per item and step instead of O(n^2 m)) would make it cheap.

What is left out: a transducer's error that the data make observable is still
considered here, as if never learned (conservative), and the time variation of the skid
friction along the face enters as a constant of the friction field's sd.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from model.params import ShearerParams

from .problem import GROUPS

__all__ = ["ConsiderItem", "consider_items", "perturb"]

#: Where each transducer kind is logged: (topic, field) of each instance.
TRANSDUCER_FIELDS: dict[str, tuple[tuple[str, str], ...]] = {
    "drive_torque": (("/cutter", "torque_left_nm"), ("/cutter", "torque_right_nm")),
    "haulage_force": (("/haulage", "force_left_n"), ("/haulage", "force_right_n")),
    "cylinder_moment": (("/hydraulics", "moment_left_nm"),
                        ("/hydraulics", "moment_right_nm")),
    "arm_angle": (("/hydraulics", "arm_angle_left_rad"),
                  ("/hydraulics", "arm_angle_right_rad")),
    "inclinometer": (("/inclinometer", "pitch_rad"),),
    "accelerometer": tuple((g.topic, f) for g in GROUPS if g.topic.startswith("/imu/")
                           for f in g.fields if f.startswith("linear_acceleration")),
    "gyro": tuple((g.topic, "angular_velocity.z") for g in GROUPS
                  if g.topic.startswith("/imu/")),
    "strain": tuple(("/strain", f) for f in GROUPS[-1].fields),
}


@dataclass(frozen=True, slots=True)
class ConsiderItem:
    """One uncertain constant: a parameter (``section.key``) or a logged channel's gain or
    zero (``topic``, ``field``), with its 1-sigma ``sd`` (SI; a gain's as a fraction, a
    strain's zero in microstrain as logged)."""

    name: str
    kind: str                 # "param", "gain" or "zero"
    target: tuple[str, str]   # (section, key) or (topic, field)
    sd: float


def _section_of(params: ShearerParams, key: str) -> str:
    for section in ("chassis", "arm", "environment"):
        if hasattr(getattr(params, section), key):
            return section
    raise KeyError(key)


def consider_items(params: ShearerParams, *, strain_gains_known: bool = False,
                   strain_gain_sd: Sequence[float] | None = None) -> list[ConsiderItem]:
    r"""Every uncertain constant of the parameter file that moves the force estimates.

    ``strain_gains_known``: the gains come from a calibration; their remaining sd is
    ``strain_gain_sd`` (fractions; none: left out). A zero that drifts with temperature
    is considered with its installation sd and the drift over the machine's temperature
    range (``[temperature]``, uniform between ambient and cutting: rms
    :math:`\Delta T/\sqrt 3`) in quadrature; a cylinder's seal friction, which holds the
    ram anywhere within its band at rest, is a zero too.
    """
    items: list[ConsiderItem] = []
    for name, tol in params.parameter_tolerances().items():
        if tol.sd > 0.0:
            items.append(ConsiderItem(name, "param", (_section_of(params, name), name),
                                      tol.sd))
    temp = params.temperature
    swing = abs(temp.cutting - temp.ambient) / math.sqrt(3.0)
    st = params.sensor_tolerance
    seal = st.cylinder_seal * st.cylinder_moment_fs
    for kind, tr in params.transducer_tolerances().items():
        zero = math.hypot(tr.zero_sd, tr.drift_sd * swing)
        if kind == "cylinder_moment":
            zero = math.hypot(zero, seal)
        for j, (topic, fld) in enumerate(TRANSDUCER_FIELDS[kind]):
            label = f"{topic}.{fld}"
            gain = tr.gain_sd
            if kind == "strain" and strain_gains_known:
                gain = 0.0 if strain_gain_sd is None else float(strain_gain_sd[j])
            if gain > 0.0:
                items.append(ConsiderItem(f"{label} gain", "gain", (topic, fld), gain))
            if zero > 0.0:
                items.append(ConsiderItem(f"{label} zero", "zero", (topic, fld), zero))
    return items


def perturb(item: ConsiderItem) -> tuple[Callable[[ShearerParams], ShearerParams],
                                         Callable[[dict[str, dict[str, np.ndarray]]], None]]:
    """The item moved by its sd: a change of the parameters and a change of the logged
    samples (in place on a span); the one that does not apply is the identity."""
    def same_params(p: ShearerParams) -> ShearerParams:
        return p

    def same_span(span: dict[str, dict[str, np.ndarray]]) -> None:
        return None

    if item.kind == "param":
        section, key = item.target

        def moved(p: ShearerParams) -> ShearerParams:
            return p.replace(section, **{key: getattr(getattr(p, section), key) + item.sd})
        return moved, same_span
    topic, fld = item.target
    if item.kind == "gain":
        def scaled(span: dict[str, dict[str, np.ndarray]]) -> None:
            span[topic][fld] = span[topic][fld] * (1.0 + item.sd)
        return same_params, scaled

    def shifted(span: dict[str, dict[str, np.ndarray]]) -> None:
        span[topic][fld] = span[topic][fld] + item.sd
    return same_params, shifted
