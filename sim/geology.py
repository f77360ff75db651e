r"""The face the simulator cuts: pans, seam horizons, rock bands and coal hardness.

Everything is a profile along the face on a regular grid (``[geology].grid_step``), in
the global frame: ``x`` along the face (0 at the maingate), ``y`` up.

- The *mining floor* undulates gently (``floor_amplitude`` over ``floor_wavelength``);
  the conveyor pans lie on it, their tops ``pan_height`` higher with small angular
  misalignments at the pan joints (``pan_step_sd``). The skids ride on the pan tops.
- Horizon control plans the leading drum's top at the mining floor plus the seam height
  and the trailing drum's bottom at the mining floor (physics.md "arm angles").
- The geological horizons lie ``horizon_margin`` outside the planned cut, except in
  *rock bands* (seam undulation the horizon control does not know): there the roof dips
  (or the floor rises) by up to ``depth_m`` into the cut, with cosine tapers of
  ``band_taper`` at both ends. Rock is shale or sandstone (``ratio_shale``,
  ``ratio_sandstone`` times the coal's ``K_c``; physics.md).
- Coal hardness is a lognormal multiplier with coefficient of variation ``hardness_cov``
  (domain-facts 2.3), split between the seam's plies (layers across the cutting height,
  ``ply_share`` of the log-variance, ``ply_thickness`` thick) and a field along the face
  (correlation length ``hardness_length``, drawn anew for every web). Both are stored
  as a pick sees them: averaged over its breakage zone (:data:`PICK_AVERAGING_M`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from model.params import ShearerParams

from . import _kernels as kern

__all__ = [
    "MATERIAL_CODES",
    "Band",
    "Face",
    "build_face",
    "gaussian_ar1",
    "hardness_profile",
    "ply_profile",
    "random_bands",
]

#: Material codes stored in the face grid (0 = coal).
MATERIAL_CODES: dict[str, int] = {"coal": 0, "shale": 1, "sandstone": 2}


@dataclass(frozen=True, slots=True)
class Band:
    """A rock band reaching into the cut between ``start_m`` and ``end_m`` along the face."""

    start_m: float
    end_m: float
    contact: Literal["roof", "floor"]
    depth_m: float
    material: Literal["shale", "sandstone"]

    def __post_init__(self) -> None:
        if not self.end_m > self.start_m:
            raise ValueError(f"band end {self.end_m} m must exceed its start {self.start_m} m")
        if self.depth_m <= 0.0:
            raise ValueError(f"band depth must be > 0, got {self.depth_m} m")


@dataclass(slots=True)
class Face:
    """Face grid ``rows[k, i]`` at ``x = x0 + i dx`` (row indices in :mod:`sim._kernels`)."""

    x0_m: float
    dx_m: float
    rows: np.ndarray
    bands: tuple[Band, ...]

    @property
    def x_m(self) -> np.ndarray:
        return self.x0_m + self.dx_m * np.arange(self.rows.shape[1])

    def reset_bench(self, params: ShearerParams) -> None:
        """A new pass: before the leading drum passes, the bench is its nominal bottom."""
        self.rows[kern.F_BENCH] = self.rows[kern.F_ROOF_PLAN] - params.drum.diameter


def _band_shape(x: np.ndarray, band: Band, taper: float) -> np.ndarray:
    """0..1 profile of a band with cosine ramps of length ``taper`` inside its ends."""
    ramp = min(taper, 0.5 * (band.end_m - band.start_m))
    up = np.clip((x - band.start_m) / ramp, 0.0, 1.0)
    down = np.clip((band.end_m - x) / ramp, 0.0, 1.0)
    return np.asarray(0.5 - 0.5 * np.cos(math.pi * np.minimum(up, down)))


#: Length of coal a pick's force averages (boxcar-equivalent width) [m]: the breakage
#: zone of one chip, crushed zone and chip, which reaches the breakout length ahead of
#: the tip (:data:`model.cutting.BREAKOUT_CHIPS` = 4 chip thicknesses of a mean chip of
#: about 45-60 mm at 6 m/min).
PICK_AVERAGING_M = 0.2


def _smoothing_weights(step: float, width: float) -> np.ndarray:
    """Gaussian weights (unit sum) with the second moment of a ``width`` boxcar."""
    sd = width / math.sqrt(12.0) / step
    if sd < 1e-3:
        return np.ones(1)
    half = max(1, math.ceil(3.0 * sd))
    k = np.arange(-half, half + 1)
    w = np.exp(-0.5 * (k / sd) ** 2)
    return np.asarray(w / w.sum())


def gaussian_ar1(n: int, step: float, length: float, rng: np.random.Generator,
                 average: float = 0.0) -> np.ndarray:
    r"""Unit-variance Gaussian field on a grid: AR(1), exponential correlation.

    :math:`g_i = \rho g_{i-1} + \sqrt{1-\rho^2}\,\epsilon_i`, :math:`\rho = e^{-\Delta/\ell}`,
    averaged over ``average`` metres (:func:`_smoothing_weights`) and rescaled to unit
    variance.
    """
    rho = math.exp(-step / length)
    eps = rng.standard_normal(n)
    g = np.empty(n)
    g[0] = eps[0]
    a = math.sqrt(1.0 - rho * rho)
    # A first-order recursion: a short loop over the grid (a few thousand cells).
    for i in range(1, n):
        g[i] = rho * g[i - 1] + a * eps[i]
    w = _smoothing_weights(step, average)
    if w.size > 1:
        half = w.size // 2
        g = np.convolve(np.pad(g, half, mode="reflect"), w, mode="valid")
        lag = np.abs(np.subtract.outer(np.arange(w.size), np.arange(w.size)))
        g /= math.sqrt(float(w @ (rho ** lag) @ w))   # variance of the averaged AR(1)
    return g


def _lognormal_ar1(n: int, step: float, length: float, log_var: float,
                   rng: np.random.Generator, average: float = 0.0) -> np.ndarray:
    r"""Unit-mean lognormal field on a grid: :math:`\eta = \exp(\sigma g - \sigma^2/2)`
    with ``g`` from :func:`gaussian_ar1` and :math:`\sigma^2` = ``log_var``.

    Why the average: a pick's force is set by the coal it breaks, its crushed zone and
    chip, not by the hardness at a point, so what the picks see is the field averaged
    over that zone. The exponential (Ornstein-Uhlenbeck) field itself is rough at every
    scale: looked up point by point, its increments over a few centimetres of tip travel
    would put content at high drum orders that no cut coal shows. The rescaling keeps
    ``hardness_cov`` the CoV of the hardness the picks see.
    """
    sigma = math.sqrt(log_var)
    g = gaussian_ar1(n, step, length, rng, average)
    return np.asarray(np.exp(sigma * g - 0.5 * sigma * sigma))


def hardness_profile(n: int, params: ShearerParams, rng: np.random.Generator) -> np.ndarray:
    r"""Along-face hardness multipliers (unit mean) of one web on ``n`` grid cells.

    Coal hardness is lognormal with :math:`\sigma^2 = \ln(1 + CoV^2)` in all; the share
    ``1 - ply_share`` of that log-variance varies along the face with correlation length
    ``hardness_length``, the rest across the plies (:func:`ply_profile`).
    """
    log_var = math.log1p(params.cutting.hardness_cov**2) * (1.0 - params.geology.ply_share)
    return _lognormal_ar1(n, params.geology.grid_step, params.cutting.hardness_length,
                          log_var, rng, PICK_AVERAGING_M)


def ply_profile(n: int, params: ShearerParams, rng: np.random.Generator) -> np.ndarray:
    r"""Hardness multipliers of the seam's plies by height above the planned floor.

    Coal seams are layered: the plies run along the face, so a drum cuts the same
    layers all along it and averages them over its cutting height, while each pick
    meets them at fixed drum angles. Carries ``ply_share`` of the hardness log-variance
    with vertical correlation length ``ply_thickness``.
    """
    log_var = math.log1p(params.cutting.hardness_cov**2) * params.geology.ply_share
    return _lognormal_ar1(n, params.geology.grid_step, params.geology.ply_thickness,
                          log_var, rng, PICK_AVERAGING_M)


def random_bands(params: ShearerParams, rng: np.random.Generator) -> tuple[Band, ...]:
    """Rock bands on ``band_fraction_min..max`` of the face (physics.md "A shift")."""
    geo, face_length = params.geology, params.seam.face_length
    target = rng.uniform(geo.band_fraction_min, geo.band_fraction_max) * face_length
    bands: list[Band] = []
    covered = 0.0
    for _ in range(1000):
        if covered >= target:
            break
        length = rng.uniform(geo.band_length_min, geo.band_length_max)
        start = rng.uniform(0.0, face_length - length)
        if any(start < b.end_m + 1.0 and start + length > b.start_m - 1.0 for b in bands):
            continue
        contact: Literal["roof", "floor"] = "roof" if rng.random() < 0.5 else "floor"
        material: Literal["shale", "sandstone"] = (
            "sandstone" if rng.random() < geo.sandstone_fraction else "shale")
        bands.append(Band(start, start + length, contact,
                          float(rng.uniform(geo.band_depth_min, geo.band_depth_max)), material))
        covered += length
    return tuple(sorted(bands, key=lambda b: b.start_m))


def build_face(params: ShearerParams, bands: tuple[Band, ...],
               rng: np.random.Generator) -> Face:
    """Lay out pans, planned and geological horizons, bands and a first hardness field."""
    geo = params.geology
    pad = params.chassis.P + params.arm.L_r + params.drum.diameter + geo.band_taper
    x0 = -pad
    n = math.ceil((params.seam.face_length + 2.0 * pad) / geo.grid_step) + 1
    x = x0 + geo.grid_step * np.arange(n)
    phase = rng.uniform(0.0, 2.0 * math.pi)
    floor_mine = geo.floor_amplitude * np.sin(2.0 * math.pi * x / geo.floor_wavelength + phase)
    n_joints = math.ceil((x[-1] - x0) / geo.pan_length) + 2
    joints = x0 + geo.pan_length * np.arange(n_joints)
    offsets = rng.normal(0.0, geo.pan_step_sd, n_joints)
    pan_top = floor_mine + geo.pan_height + np.interp(x, joints, offsets)
    roof_plan = floor_mine + params.seam.height
    roof = roof_plan + geo.horizon_margin
    floor = floor_mine - geo.horizon_margin
    roof_mat = np.full(n, float(MATERIAL_CODES["shale"]))
    floor_mat = np.full(n, float(MATERIAL_CODES["shale"]))
    for band in bands:
        shape = _band_shape(x, band, geo.band_taper)
        inside = shape > 0.0
        reach = shape * (band.depth_m + geo.horizon_margin)
        code = float(MATERIAL_CODES[band.material])
        if band.contact == "roof":
            roof = roof - reach
            roof_mat[inside] = code
        else:
            floor = floor + reach
            floor_mat[inside] = code
    rows = np.zeros((kern.N_FACE, n))
    rows[kern.F_PAN] = pan_top
    rows[kern.F_FLOOR] = floor
    rows[kern.F_ROOF] = roof
    rows[kern.F_ROOF_MAT] = roof_mat
    rows[kern.F_FLOOR_MAT] = floor_mat
    rows[kern.F_HARD] = hardness_profile(n, params, rng)
    rows[kern.F_ROOF_PLAN] = roof_plan
    rows[kern.F_FLOOR_PLAN] = floor_mine
    rows[kern.F_PLY] = ply_profile(n, params, rng)
    face = Face(x0_m=x0, dx_m=geo.grid_step, rows=rows, bands=bands)
    face.reset_bench(params)
    return face
