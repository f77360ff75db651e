"""Sensor data of a span of the log, arranged on the estimator's step grid.

The estimator steps on a fixed grid ``t_k = t0 + k dt``. Each sample of a measurement
channel joins the step nearest to it (``|tau| <= dt/2``) and is modelled at its own time
offset ``tau`` (see :mod:`estimator._kernels`). Known inputs ``u`` and the orientations
``theta_p`` are interpolated to the step times and the step midpoints.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

__all__ = ["GROUPS", "INPUT_FIELDS", "Grid", "GroupSpec", "Problem", "SensorSpan", "build_problem"]

#: Sensor data as read from a log: topic -> field -> array, each with "log_time_ns".
SensorSpan = Mapping[str, Mapping[str, np.ndarray]]


@dataclass(frozen=True, slots=True)
class GroupSpec:
    """A measurement channel: its topic, row kinds (MEASUREMENT_NAMES indices), fields."""

    topic: str
    kinds: tuple[int, ...]
    fields: tuple[str, ...]
    scale: float = 1.0   # multiplies the raw values (microstrain -> strain)


GROUPS: tuple[GroupSpec, ...] = (
    GroupSpec("/imu/chassis_left", (2, 10, 11),
              ("angular_velocity.z", "linear_acceleration.x", "linear_acceleration.y")),
    GroupSpec("/imu/chassis_right", (2, 12, 13),
              ("angular_velocity.z", "linear_acceleration.x", "linear_acceleration.y")),
    GroupSpec("/imu/arm_left", (3, 14, 15),
              ("angular_velocity.z", "linear_acceleration.x", "linear_acceleration.y")),
    GroupSpec("/imu/arm_right", (4, 16, 17),
              ("angular_velocity.z", "linear_acceleration.x", "linear_acceleration.y")),
    GroupSpec("/ins/velocity", (1,), ("vertical_m_s",)),
    GroupSpec("/haulage", (0,), ("speed_m_s",)),
    GroupSpec("/cutter", (5, 6), ("speed_left_rad_s", "speed_right_rad_s")),
    GroupSpec("/strain", (7, 8, 9),
              ("chassis_microstrain", "arm_left_microstrain", "arm_right_microstrain"), 1e-6),
)

#: Known inputs and parameters: (topic, field) for u = [F_hl, F_hr, T_dl, T_dr, M_rl, M_rr],
#: theta_p = [theta_z, beta_l, beta_r], drum angles and speeds, haulage speed.
INPUT_FIELDS: dict[str, tuple[str, str]] = {
    "F_hl": ("/haulage", "force_left_n"),
    "F_hr": ("/haulage", "force_right_n"),
    "T_dl": ("/cutter", "torque_left_nm"),
    "T_dr": ("/cutter", "torque_right_nm"),
    "M_rl": ("/hydraulics", "moment_left_nm"),
    "M_rr": ("/hydraulics", "moment_right_nm"),
    "theta_z": ("/inclinometer", "pitch_rad"),
    "beta_l": ("/hydraulics", "arm_angle_left_rad"),
    "beta_r": ("/hydraulics", "arm_angle_right_rad"),
    "theta_dl": ("/cutter", "angle_left_rad"),
    "theta_dr": ("/cutter", "angle_right_rad"),
    "omega_l": ("/cutter", "speed_left_rad_s"),
    "omega_r": ("/cutter", "speed_right_rad_s"),
    "d_dot": ("/haulage", "speed_m_s"),
    "face_m": ("/haulage", "face_position_m"),
}


@dataclass(frozen=True, slots=True)
class Grid:
    """The step grid: ``t_k = t0_ns + k * dt`` for ``k in [0, n_steps)``."""

    t0_ns: int
    dt: float
    n_steps: int

    def time_ns(self, k: np.ndarray | int) -> np.ndarray:
        """Step times [ns since the epoch] of step indices ``k``."""
        return self.t0_ns + np.round(np.asarray(k) * self.dt * 1e9).astype(np.int64)


@dataclass(slots=True)
class Problem:
    """Arrays of steps ``[k0, k1)`` in the layout the kernels take."""

    k0: int
    k1: int
    theta_p: np.ndarray      # (N, 3)
    s_f: np.ndarray          # (N,)
    u_mid: np.ndarray        # (N, 6) mean over [t_k, t_k + dt]
    u_k: np.ndarray          # (N, 6) at t_k
    u_rate: np.ndarray       # (N, 6) slope of u around t_k [unit/s]
    drum_theta: np.ndarray   # (N, 2) unwrapped
    drum_omega: np.ndarray   # (N, 2)
    face_m: np.ndarray       # (N,)
    step_ptr: np.ndarray     # (N + 1,) into the observation arrays (relative to k0)
    obs_group: np.ndarray    # (n_obs,)
    obs_tau: np.ndarray      # (n_obs,) seconds
    obs_z: np.ndarray        # (n_obs, 3)
    dropped_nan: dict[str, int] = field(default_factory=dict)
    #: The transition's inputs at step ``k0 - 1`` (theta_p, s_f, u_mid, drum_theta,
    #: drum_omega): the transition into step ``k0`` starts there.
    before: tuple[np.ndarray, float, np.ndarray, np.ndarray, np.ndarray] | None = None
    #: input samples of the window rejected as spikes, per channel (bridged)
    rejected_inputs: dict[str, int] = field(default_factory=dict)

    @property
    def n(self) -> int:
        return self.k1 - self.k0

    def inputs_before(self, i: int) -> tuple[np.ndarray, float, np.ndarray, np.ndarray,
                                             np.ndarray]:
        """The transition's inputs at the step before index ``i`` (of this problem)."""
        if i > 0:
            return (self.theta_p[i - 1], float(self.s_f[i - 1]), self.u_mid[i - 1],
                    self.drum_theta[i - 1], self.drum_omega[i - 1])
        if self.before is None:
            raise ValueError(f"no inputs before step {self.k0}")
        return self.before


def _interp(t: np.ndarray, tt: np.ndarray, vv: np.ndarray) -> np.ndarray:
    ok = np.isfinite(vv)
    if not ok.all():
        tt, vv = tt[ok], vv[ok]
    if tt.size == 0:
        return np.full(t.shape, np.nan)
    return np.interp(t, tt, vv)


def _first_of_equal_times(cols: Mapping[str, np.ndarray]) -> Mapping[str, np.ndarray]:
    """The rows of a time-sorted channel without the repeats of a time (first kept)."""
    t = np.asarray(cols["log_time_ns"])
    if t.size < 2:
        return cols
    keep = np.empty(t.size, dtype=bool)
    keep[0] = True
    np.not_equal(t[1:], t[:-1], out=keep[1:])
    if keep.all():
        return cols
    return {k: np.asarray(v)[keep] for k, v in cols.items()}


def _used_fields() -> dict[str, tuple[str, ...]]:
    out: dict[str, list[str]] = {}
    for spec in GROUPS:
        out.setdefault(spec.topic, []).extend(spec.fields)
    for topic, fld in INPUT_FIELDS.values():
        out.setdefault(topic, []).append(fld)
    return {k: tuple(dict.fromkeys(v)) for k, v in out.items()}


def _count_nonfinite(span: SensorSpan, grid: Grid, k0: int, k1: int) -> dict[str, int]:
    """Samples of steps ``[k0, k1)`` with a NaN or infinite value in a field we use."""
    counts: dict[str, int] = {}
    for topic, fields in _used_fields().items():
        cols = span.get(topic)
        if cols is None or not all(f in cols for f in fields):
            continue
        t = (np.asarray(cols["log_time_ns"]) - grid.t0_ns) * 1e-9
        ks = np.floor(t / grid.dt + 0.5).astype(np.int64)
        inside = (ks >= k0) & (ks < k1)
        bad = np.zeros(t.shape, dtype=bool)
        for f in fields:
            bad |= ~np.isfinite(np.asarray(cols[f], dtype=np.float64))
        n = int((inside & bad).sum())
        if n:
            counts[topic] = n
    return counts


#: The known inputs whose samples are checked for spikes: (topic, field) of F_h, T_d, M_r.
GATED_INPUTS = ("F_hl", "F_hr", "T_dl", "T_dr", "M_rl", "M_rr")
#: Samples in the running median of the spike test: 5 at 100 Hz (50 ms) follows the drum
#: harmonics (up to 10 Hz) and a step in two samples, and outvotes a lone bad sample.
SPIKE_WINDOW = 5
#: A sample whose residual from the running median exceeds this many times the span's
#: 99th percentile of that residual is a spike. The percentile scales with what the
#: channel really does (its noise, its harmonics, the tails of a drive controller's
#: signal) and ignores up to 1 % of bad samples; ten times it is 26 sds of Gaussian
#: noise, while a transducer fault, a bit flip or a unit glitch is orders beyond.
SPIKE_FACTOR = 10.0
#: The residual's quantile that sets the spike test's scale.
SPIKE_QUANTILE = 0.99


def _reject_input_spikes(span: SensorSpan, grid: Grid, k0: int, k1: int,
                         ) -> tuple[SensorSpan, dict[str, int]]:
    """The span with each known input's spikes set to NaN (bridged by interpolation, as a
    NaN sample is), and the number rejected per channel inside steps ``[k0, k1)``.

    A spike is a sample whose residual from the running median of :data:`SPIKE_WINDOW`
    samples is more than :data:`SPIKE_FACTOR` times the span's :data:`SPIKE_QUANTILE`
    quantile of that residual. An input feeds the plant
    directly: one haulage force of 1e12 N would otherwise drive the state non-finite.
    """
    from scipy.ndimage import median_filter

    out = dict(span)
    counts: dict[str, int] = {}
    for name in GATED_INPUTS:
        topic, fld = INPUT_FIELDS[name]
        cols = out.get(topic)
        if cols is None or fld not in cols:
            continue
        v = np.asarray(cols[fld], dtype=np.float64)
        ok = np.isfinite(v)
        if ok.sum() < 2 * SPIKE_WINDOW:
            continue
        vf = v[ok]
        r = vf - median_filter(vf, size=SPIKE_WINDOW, mode="nearest")
        scale = float(np.quantile(np.abs(r), SPIKE_QUANTILE))
        scale = max(scale, 1e-9 * float(np.median(np.abs(vf))), 1e-300)
        spike = np.zeros(v.shape, dtype=bool)
        spike[ok] = np.abs(r) > SPIKE_FACTOR * scale
        if not spike.any():
            continue
        t = (np.asarray(cols["log_time_ns"]) - grid.t0_ns) * 1e-9
        ks = np.floor(t / grid.dt + 0.5).astype(np.int64)
        n = int((spike & (ks >= k0) & (ks < k1)).sum())
        if n:
            counts[topic] = counts.get(topic, 0) + n
        cols = dict(cols)
        cols[fld] = np.where(spike, np.nan, v)
        out[topic] = cols
    return out, counts


def unwrap_angle(angle: np.ndarray, t_s: np.ndarray | None = None,
                 speed: np.ndarray | None = None) -> np.ndarray:
    """Unwrap a drum angle [rad].

    Without ``t_s`` and ``speed`` the angle must be sampled fast enough (< pi per
    sample). With them, each increment is the one (modulo 2 pi) nearest to the mean
    measured speed times the time between the samples, which also bridges a dropout
    of the channel of many revolutions; at the usual rate the two agree.
    """
    ok = np.isfinite(angle)
    out = np.full(angle.shape, np.nan)
    a = angle[ok]
    if t_s is None or speed is None or a.size < 2:
        out[ok] = np.unwrap(a)
        return out
    w = speed[ok]
    expected = 0.5 * (w[1:] + w[:-1]) * np.diff(t_s[ok])
    expected = np.where(np.isfinite(expected), expected, 0.0)
    turns = np.round((expected - np.diff(a)) / (2 * np.pi))
    out[ok] = a + 2 * np.pi * np.concatenate([[0.0], np.cumsum(turns)])
    return out


def build_problem(span: SensorSpan, grid: Grid, k0: int, k1: int, *,
                  stiction_speed: float) -> Problem:
    """Arrange a span of sensor data for steps ``[k0, k1)``.

    ``span`` must hold every sample of the measurement channels with times in
    ``[t_k0 - dt/2, t_k1 - dt/2)`` and input samples around that window (for
    interpolation), each channel sorted by time. Values that are NaN or infinite are
    skipped (a measurement row with one is dropped whole, an input is interpolated
    across it); ``dropped_nan`` counts, per channel, the samples of the window with
    any such value. Of samples with equal times only the first is used (a duplicated
    sample; :mod:`estimator.timebase` counts them).
    """
    span = {topic: _first_of_equal_times(cols) for topic, cols in span.items()}
    dropped = _count_nonfinite(span, grid, k0, k1)
    span, rejected = _reject_input_spikes(span, grid, k0, k1)
    # the inputs from step k0 - 1 on: the transition into step k0 starts there
    N = k1 - k0 + 1
    k = np.arange(k0 - 1, k1)
    t_rel = k * grid.dt                              # seconds since t0

    def input_at(name: str, t: np.ndarray) -> np.ndarray:
        topic, fld = INPUT_FIELDS[name]
        cols = span[topic]
        tt = (cols["log_time_ns"] - grid.t0_ns) * 1e-9
        vv = np.asarray(cols[fld], dtype=np.float64)
        if name in ("theta_dl", "theta_dr"):
            speed = INPUT_FIELDS["omega_l" if name == "theta_dl" else "omega_r"][1]
            vv = unwrap_angle(vv, tt, np.asarray(cols[speed], dtype=np.float64))
        return _interp(t, tt, vv)

    u_names = ("F_hl", "F_hr", "T_dl", "T_dr", "M_rl", "M_rr")
    # The mean of each input over the step [t_k, t_k + dt] (what the mean propagation
    # integrates): Simpson's rule on the linear interpolant of the 100 Hz samples.
    u_mid = np.zeros((N, 6))
    for w, f in ((1 / 6, 0.0), (4 / 6, 0.5), (1 / 6, 1.0)):
        u_mid += w * np.column_stack([input_at(nm, t_rel + f * grid.dt) for nm in u_names])
    u_k = np.column_stack([input_at(nm, t_rel) for nm in u_names])
    h = 0.5 * grid.dt
    u_rate = (np.column_stack([input_at(nm, t_rel + h) for nm in u_names])
              - np.column_stack([input_at(nm, t_rel - h) for nm in u_names])) / grid.dt
    theta_p = np.column_stack([input_at(nm, t_rel) for nm in ("theta_z", "beta_l", "beta_r")])
    drum_theta = np.column_stack([input_at("theta_dl", t_rel), input_at("theta_dr", t_rel)])
    drum_omega = np.column_stack([input_at("omega_l", t_rel), input_at("omega_r", t_rel)])
    # Friction direction from the haulage speed, averaged over 0.1 s: the encoder noise
    # (1 mm/s) must not flip the friction of a machine at rest.
    v = np.zeros(N)
    for f in np.linspace(-0.05, 0.05, 11):
        v += input_at("d_dot", t_rel + f) / 11
    s_f = np.tanh(v / stiction_speed)
    face_m = input_at("face_m", t_rel)
    before = (theta_p[0].copy(), float(s_f[0]), u_mid[0].copy(), drum_theta[0].copy(),
              drum_omega[0].copy())
    theta_p, s_f, u_mid, u_k, u_rate = theta_p[1:], s_f[1:], u_mid[1:], u_k[1:], u_rate[1:]
    drum_theta, drum_omega, face_m = drum_theta[1:], drum_omega[1:], face_m[1:]
    N = k1 - k0

    groups, taus, zs, steps = [], [], [], []
    for g, spec in enumerate(GROUPS):
        cols = span.get(spec.topic)
        if cols is None:
            continue
        t = (np.asarray(cols["log_time_ns"]) - grid.t0_ns) * 1e-9
        z = np.column_stack([np.asarray(cols[f], dtype=np.float64) for f in spec.fields])
        z = z * spec.scale
        ks = np.floor(t / grid.dt + 0.5).astype(np.int64)
        inside = (ks >= k0) & (ks < k1)
        finite = np.isfinite(z).all(axis=1)
        sel = inside & finite
        ks = ks[sel]
        steps.append(ks - k0)
        groups.append(np.full(ks.size, g, dtype=np.int64))
        taus.append(t[sel] - ks * grid.dt)
        zz = np.zeros((ks.size, 3))
        zz[:, : z.shape[1]] = z[sel]
        zs.append(zz)
    if steps:
        step_arr = np.concatenate(steps)
        group_arr = np.concatenate(groups)
        order = np.lexsort((group_arr, step_arr))
        step_arr = step_arr[order]
        obs_group = group_arr[order]
        obs_tau = np.concatenate(taus)[order]
        obs_z = np.concatenate(zs)[order]
    else:
        step_arr = np.zeros(0, dtype=np.int64)
        obs_group = np.zeros(0, dtype=np.int64)
        obs_tau = np.zeros(0)
        obs_z = np.zeros((0, 3))
    step_ptr = np.searchsorted(step_arr, np.arange(N + 1)).astype(np.int64)
    return Problem(k0, k1, theta_p, s_f, u_mid, u_k, u_rate, drum_theta, drum_omega, face_m,
                   step_ptr, obs_group, obs_tau, obs_z, dropped, before, rejected)
