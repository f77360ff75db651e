r"""Shaping filters for the unknown forces, Eq. (17)-(19) and Sec. 6 / Fig. 7 of the paper.

Each unknown force is the output of a shaping filter: a free integrator (the step that
makes the estimate unbiased, by the internal model principle) plus sinusoids at drum
orders ``k`` (order 2 = twice drum speed, the lacing's fundamental; the paper's
harmonic-7 filter holds orders 2, 4, ..., 14).

The paper writes each sinusoid as an oscillator :math:`\dot a = \omega b,\ \dot b = -\omega a`
at a fixed :math:`\omega`. Here the force is periodic in *drum angle*, so the sinusoid of
order ``k`` is written in Fourier coefficients that perform random walks,

.. math::
    y_j = s_j + \sum_k \left(a_{jk} \cos k\theta + b_{jk} \sin k\theta\right),
    \qquad \dot s_j = w_{s}, \quad \dot a_{jk} = w_{a}, \quad \dot b_{jk} = w_{b},

with :math:`\theta` the measured drum angle. With :math:`\theta = \Omega t` this is the
paper's oscillator in rotated coordinates (the two are related by a time-varying rotation,
and an isotropic process noise is invariant under it), so the internal model is the same;
the phase simply follows the measured drum angle, and the frequency the measured speed.
:func:`oscillator_matrices` gives the paper's LTI form for the observability test.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .plant import FORCE_NAMES, N_FORCES

__all__ = ["DESIGNS", "ShapingDesign", "get_design"]

#: Which drum's angle gives each force its phase (0 left, 1 right), by FORCE_NAMES order.
FORCE_DRUM = (0, 1, 0, 1, 0, 1, 0, 1)
EVEN7 = (2, 4, 6, 8, 10, 12, 14)


@dataclass(frozen=True, slots=True)
class ShapingDesign:
    """Which drum orders each of the 8 forces carries besides its step.

    Attributes
    ----------
    name : str
    orders : tuple of 8 tuples of int
        Drum orders of the sinusoids of each force (FORCE_NAMES order).
    """

    name: str
    orders: tuple[tuple[int, ...], ...]

    def __post_init__(self) -> None:
        if len(self.orders) != N_FORCES:
            raise ValueError(f"design {self.name}: needs orders for {N_FORCES} forces")
        for j, o in enumerate(self.orders):
            if any(k < 1 for k in o) or len(set(o)) != len(o):
                raise ValueError(f"design {self.name}: bad orders {o} for {FORCE_NAMES[j]}")

    @property
    def n_states(self) -> int:
        """Number of shaping-filter states."""
        return sum(1 + 2 * len(o) for o in self.orders)

    def layout(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Index arrays describing the state layout (within the shaping-filter block).

        Returns
        -------
        force_of : (n_f,) int   force index of each state
        order_of : (n_f,) int   drum order (0 for the step)
        kind_of  : (n_f,) int   0 step, 1 cosine coefficient, 2 sine coefficient
        step_idx : (8,) int     index of each force's step state
        """
        force_of: list[int] = []
        order_of: list[int] = []
        kind_of: list[int] = []
        step_idx: list[int] = []
        for j, orders in enumerate(self.orders):
            step_idx.append(len(force_of))
            force_of.append(j)
            order_of.append(0)
            kind_of.append(0)
            for k in orders:
                force_of += [j, j]
                order_of += [k, k]
                kind_of += [1, 2]
        return (np.array(force_of), np.array(order_of), np.array(kind_of), np.array(step_idx))

    def output_matrix(self, theta_l: float, theta_r: float) -> np.ndarray:
        r""":math:`H_f(\theta)`, shape (8, n_f): ``y_f = H_f x_f`` at the given drum angles."""
        force_of, order_of, kind_of, _ = self.layout()
        H = np.zeros((N_FORCES, self.n_states))
        theta = np.where(np.array(FORCE_DRUM)[force_of] == 0, theta_l, theta_r)
        phase = order_of * theta
        H[force_of, np.arange(self.n_states)] = np.where(
            kind_of == 0, 1.0, np.where(kind_of == 1, np.cos(phase), np.sin(phase)))
        return H

    def oscillator_matrices(self, drum_speed_l: float,
                            drum_speed_r: float) -> tuple[np.ndarray, np.ndarray]:
        r"""The paper's LTI shaping filter, Eq. (17)-(18), at fixed drum speeds.

        Returns ``(F_f, H_f)``: ``F_f`` block diagonal (0 for steps, rotation blocks
        ``[[0, w], [-w, 0]]`` with ``w = k * speed``), ``H_f`` picking step plus cosines.
        """
        force_of, order_of, kind_of, _ = self.layout()
        n = self.n_states
        F = np.zeros((n, n))
        H = np.zeros((N_FORCES, n))
        for i in range(n):
            if kind_of[i] == 1:
                speed = drum_speed_l if FORCE_DRUM[force_of[i]] == 0 else drum_speed_r
                w = order_of[i] * speed
                F[i, i + 1] = w
                F[i + 1, i] = -w
            if kind_of[i] in (0, 1):
                H[force_of[i], i] = 1.0
        return F, H


def _design(name: str, normal: tuple[int, ...], cutting: tuple[int, ...]) -> ShapingDesign:
    return ShapingDesign(name, (normal, normal) + (cutting,) * 6)


#: The paper's Table 2 rows by name, plus a design carrying odd drum orders that can
#: represent a lost pick (physics.md: a 2-start drum has only even orders when healthy).
DESIGNS: dict[str, ShapingDesign] = {
    d.name: d
    for d in (
        _design("step", (), ()),
        _design("offset-sine", (2,), (2,)),
        _design("harmonic7", EVEN7, EVEN7),
        _design("harmonic7-step-normal", (), EVEN7),
        _design("harmonic7-odd", (), (1, 2, 3, 4, 5, 6, 8, 10, 12, 14)),
    )
}


def get_design(name: str) -> ShapingDesign:
    try:
        return DESIGNS[name]
    except KeyError:
        raise ValueError(f"unknown design {name!r}; choose one of {', '.join(DESIGNS)}") from None
