r"""Finding the calibration manoeuvres in a log, from the sensor channels only.

The log is cut into windows of :data:`WINDOW_S` and each window is classified from the
window means of the drum speeds (``/cutter``), the cutter drive torques (``/cutter``),
the haulage speed and drive forces (``/haulage``) and the arm angles (``/hydraulics``).
Nothing here reads a ``/truth/...`` channel or the strains being calibrated (choosing
samples by the quantity being fitted would bias the fit).

Manoeuvres
----------
flitting
    Both drums stopped (``|omega| <`` :data:`STOPPED_FRACTION` of the nominal drum speed)
    while the machine travels at a steady speed (at least :data:`FLIT_MIN_SPEED`).
    No drum touches coal, so ``F_x = F_y = 0`` and the arm strains read their zero.
load-share level
    Within flitting, a run of windows over which the haulage load-share difference
    ``D = F_hr - F_hl`` holds still (window-to-window change under :data:`LEVEL_TOL_N`
    or five times its noise). The first :data:`LEVEL_SETTLE_S` and the last window of
    a level are dropped (the drives settle after a step); a level shorter than
    :data:`LEVEL_MIN_S` after that is rejected.
steady cutting
    Both drums at speed (at least :data:`RUNNING_FRACTION` of nominal), both cutter
    drives loaded (above :data:`CUT_TORQUE_FRACTION` of the rated drum torque), the
    haulage moving (at least :data:`CUT_MIN_SPEED`) and both arms still (ranging slower
    than :data:`ARM_STILL_RAD_S`). The first :data:`CUT_SETTLE_S` of each run is dropped
    (engagement transient); a run shorter than :data:`CUT_MIN_S` is rejected.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formats import LogReader
from formats.errors import ChannelNotFoundError, FieldMissingError
from model.params import ShearerParams

from .errors import CalibrationError

__all__ = [
    "SENSOR_FIELDS",
    "Segment",
    "SensorData",
    "Windows",
    "find_cutting",
    "find_flitting",
    "find_levels",
    "read_sensors",
    "runs",
    "window_means",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Length of the classification windows [s].
WINDOW_S = 0.5
#: A drum is stopped below this fraction of the nominal drum speed [-].
STOPPED_FRACTION = 0.05
#: A drum runs at speed above this fraction of the nominal drum speed [-].
RUNNING_FRACTION = 0.8
#: Least haulage speed of a flitting window [m/s].
FLIT_MIN_SPEED = 0.05
#: Largest change of the haulage speed between neighbouring flitting windows [m/s].
FLIT_SPEED_STEADY = 0.01
#: Least length of a flitting span [s].
FLIT_MIN_S = 10.0
#: Largest window-to-window change of ``F_hr - F_hl`` within a held level [N] (or five
#: times the noise of a window mean, whichever is larger).
LEVEL_TOL_N = 2.0e3
#: Settling time dropped at the start of each held level [s].
LEVEL_SETTLE_S = 1.0
#: Least length of a held level after settling [s].
LEVEL_MIN_S = 4.0
#: Levels closer than this are the same level [N].
LEVEL_DISTINCT_N = 20.0e3
#: The held levels must span at least this much ``F_hr - F_hl`` [N].
LEVEL_MIN_SPAN_N = 40.0e3
#: Least cutter drive torque of a cutting window, as a fraction of rated drum torque [-].
CUT_TORQUE_FRACTION = 0.10
#: Least haulage speed of a cutting window [m/s].
CUT_MIN_SPEED = 0.02
#: Arms ranging faster than this are not steady [rad/s].
ARM_STILL_RAD_S = 0.2 * np.pi / 180.0
#: Engagement transient dropped at the start of each cutting run [s].
CUT_SETTLE_S = 2.0
#: Least length of a cutting run after settling [s].
CUT_MIN_S = 10.0

#: The sensor channels and fields the calibration reads (and nothing else).
SENSOR_FIELDS: dict[str, tuple[str, ...]] = {
    "/haulage": ("speed_m_s", "force_left_n", "force_right_n"),
    "/cutter": ("speed_left_rad_s", "speed_right_rad_s", "torque_left_nm",
                "torque_right_nm"),
    "/hydraulics": ("arm_angle_left_rad", "arm_angle_right_rad"),
    "/strain": ("chassis_microstrain", "arm_left_microstrain", "arm_right_microstrain"),
}


@dataclass(frozen=True, slots=True)
class Track:
    """One channel: sample times [ns] and its fields (non-finite samples kept)."""

    t_ns: IntArray
    values: dict[str, FloatArray]

    def __getitem__(self, name: str) -> FloatArray:
        return self.values[name]


@dataclass(frozen=True, slots=True)
class SensorData:
    """The channels of :data:`SENSOR_FIELDS` as read from a log."""

    path: str
    tracks: dict[str, Track]
    start_ns: int
    end_ns: int

    def __getitem__(self, topic: str) -> Track:
        return self.tracks[topic]


@dataclass(frozen=True, slots=True)
class Segment:
    """A stretch of the log the procedure looked at, and whether it was used.

    ``kind`` is ``"flitting"``, ``"level"`` (a held load-share level during flitting,
    ``level_n`` = mean ``F_hr - F_hl`` [N]) or ``"cutting"``; ``note`` says why a
    segment was rejected (empty when used).
    """

    kind: str
    start_ns: int
    end_ns: int
    used: bool
    note: str = ""
    level_n: float = float("nan")
    direction: int = 0

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) * 1e-9

    def as_dict(self, t0_ns: int) -> dict[str, Any]:
        out: dict[str, Any] = {
            "kind": self.kind,
            "start_s": round((self.start_ns - t0_ns) * 1e-9, 3),
            "end_s": round((self.end_ns - t0_ns) * 1e-9, 3),
            "used": self.used,
        }
        if self.kind == "level":
            out["level_kn"] = round(self.level_n * 1e-3, 3)
        if self.direction:
            out["direction"] = self.direction
        if self.note:
            out["note"] = self.note
        return out


@dataclass(frozen=True, slots=True)
class Windows:
    """Window means of the detection signals, window ``i`` spanning
    ``[start_ns + i W, start_ns + (i + 1) W)``."""

    start_ns: int
    width_ns: int
    means: dict[str, FloatArray] = field(default_factory=dict)
    counts: dict[str, IntArray] = field(default_factory=dict)

    @property
    def n(self) -> int:
        return len(next(iter(self.means.values())))

    def bounds(self, i0: int, i1: int) -> tuple[int, int]:
        """Log times [ns] of windows ``[i0, i1)``."""
        return self.start_ns + i0 * self.width_ns, self.start_ns + i1 * self.width_ns


def read_sensors(reader: LogReader) -> SensorData:
    """Read the channels of :data:`SENSOR_FIELDS` (a missing one is a clear error)."""
    tracks: dict[str, Track] = {}
    for topic, fields in SENSOR_FIELDS.items():
        try:
            cols = reader.read_columns(topic, list(fields))
        except ChannelNotFoundError as err:
            raise CalibrationError(
                f"{reader.path}: no channel {topic}: the calibration needs "
                f"{', '.join(SENSOR_FIELDS)}") from err
        except FieldMissingError as err:
            raise CalibrationError(f"{reader.path}: {err}") from err
        t = np.asarray(cols.log_time_ns, dtype=np.int64)
        if t.size == 0:
            raise CalibrationError(f"{reader.path}: channel {topic} has no messages")
        tracks[topic] = Track(t, {f: np.asarray(cols[f], dtype=np.float64) for f in fields})
    start = max(int(tr.t_ns[0]) for tr in tracks.values())
    end = min(int(tr.t_ns[-1]) for tr in tracks.values())
    if end - start < int(10 * WINDOW_S * 1e9):
        raise CalibrationError(f"{reader.path}: the sensor channels overlap for less than "
                               f"{10 * WINDOW_S:g} s")
    return SensorData(str(reader.path), tracks, start, end)


def window_means(t_ns: IntArray, x: FloatArray, start_ns: int, width_ns: int,
                 n: int) -> tuple[FloatArray, IntArray]:
    """Mean and count of the finite samples of ``x`` in each of ``n`` windows."""
    idx = (t_ns - start_ns) // width_ns
    ok = (idx >= 0) & (idx < n) & np.isfinite(x)
    counts = np.bincount(idx[ok], minlength=n).astype(np.int64)
    sums = np.bincount(idx[ok], weights=x[ok], minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        means = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
    return means, counts


def detection_windows(data: SensorData) -> Windows:
    """Window means of every detection signal over the overlap of the channels."""
    width = round(WINDOW_S * 1e9)
    n = int((data.end_ns - data.start_ns) // width)
    w = Windows(data.start_ns, width)
    h, c, y = data["/haulage"], data["/cutter"], data["/hydraulics"]
    signals: dict[str, tuple[IntArray, FloatArray]] = {
        "v": (h.t_ns, h["speed_m_s"]),
        "D": (h.t_ns, h["force_right_n"] - h["force_left_n"]),
        "w_l": (c.t_ns, np.abs(c["speed_left_rad_s"])),
        "w_r": (c.t_ns, np.abs(c["speed_right_rad_s"])),
        "T_l": (c.t_ns, np.abs(c["torque_left_nm"])),
        "T_r": (c.t_ns, np.abs(c["torque_right_nm"])),
        "b_l": (y.t_ns, y["arm_angle_left_rad"]),
        "b_r": (y.t_ns, y["arm_angle_right_rad"]),
    }
    for name, (t, x) in signals.items():
        w.means[name], w.counts[name] = window_means(t, x, data.start_ns, width, n)
    return w


def runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Half-open index ranges ``[i0, i1)`` of the runs of True in ``mask``."""
    m = np.concatenate(([False], np.asarray(mask, dtype=bool), [False]))
    edges = np.flatnonzero(m[1:] != m[:-1])
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _finite(*arrays: FloatArray) -> NDArray[np.bool_]:
    ok = np.ones(arrays[0].shape, dtype=bool)
    for a in arrays:
        ok &= np.isfinite(a)
    return ok


def _steady(x: FloatArray, tol: float) -> NDArray[np.bool_]:
    """Windows whose value differs from both neighbours by less than ``tol``."""
    d = np.abs(np.diff(x))
    left = np.concatenate(([np.inf], d))
    right = np.concatenate((d, [np.inf]))
    with np.errstate(invalid="ignore"):
        return (left < tol) & (right < tol)


def find_flitting(w: Windows, params: ShearerParams) -> list[Segment]:
    """Flitting spans: both drums stopped, the haulage at a steady speed."""
    stopped = STOPPED_FRACTION * params.drum.speed
    v = w.means["v"]
    with np.errstate(invalid="ignore"):
        mask = (_finite(v, w.means["w_l"], w.means["w_r"], w.means["D"])
                & (w.means["w_l"] < stopped) & (w.means["w_r"] < stopped)
                & (np.abs(v) >= FLIT_MIN_SPEED) & _steady(v, FLIT_SPEED_STEADY))
    segments = []
    for i0, i1 in runs(mask):
        # A direction change splits a span: one offset per direction.
        sign = np.sign(v[i0:i1]).astype(np.int64)
        for j0, j1 in runs(sign > 0) + runs(sign < 0):
            a, b = w.bounds(i0 + j0, i0 + j1)
            direction = int(sign[j0])
            long_enough = (j1 - j0) * WINDOW_S >= FLIT_MIN_S
            segments.append(Segment("flitting", a, b, long_enough,
                                    "" if long_enough else f"shorter than {FLIT_MIN_S:g} s",
                                    direction=direction))
    return sorted(segments, key=lambda s: s.start_ns)


def find_levels(w: Windows, flitting: list[Segment], params: ShearerParams) -> list[Segment]:
    """Held load-share levels ``F_hr - F_hl`` within the used flitting spans."""
    D, nD = w.means["D"], w.counts["D"]
    settle = round(LEVEL_SETTLE_S / WINDOW_S)
    least = round(LEVEL_MIN_S / WINDOW_S)
    levels: list[Segment] = []
    for seg in flitting:
        if not seg.used:
            continue
        i0 = int((seg.start_ns - w.start_ns) // w.width_ns)
        i1 = int((seg.end_ns - w.start_ns) // w.width_ns)
        d = D[i0:i1]
        sd_w = np.sqrt(2.0) * params.sensors.haulage_force_sd / np.sqrt(
            max(float(np.median(nD[i0:i1])), 1.0))
        tol = max(LEVEL_TOL_N, 5.0 * sd_w)
        for j0, j1 in runs(_steady(d, tol)):
            # Split a held run wherever it wanders from the mean of its group so far.
            groups, start = [], j0
            for j in range(j0 + 1, j1):
                if abs(d[j] - np.mean(d[start:j])) > tol:
                    groups.append((start, j))
                    start = j
            groups.append((start, j1))
            for g0, g1 in groups:
                # Drop the settling at the start and the window before the next step.
                a_i, b_i = i0 + g0 + settle, i0 + g1 - 1
                ok = b_i - a_i >= least
                if not ok:
                    a_i, b_i = i0 + g0, i0 + g1
                a, b = w.bounds(a_i, b_i)
                levels.append(Segment(
                    "level", a, b, ok,
                    "" if ok else f"held for less than {LEVEL_MIN_S:g} s after settling",
                    level_n=float(np.mean(D[a_i:b_i])), direction=seg.direction))
    return levels


def distinct_levels(levels: list[Segment]) -> list[float]:
    """The distinct load-share levels among the used ones [N], sorted."""
    out: list[float] = []
    for lv in sorted(s.level_n for s in levels if s.used):
        if not out or lv - out[-1] > LEVEL_DISTINCT_N:
            out.append(lv)
    return out


def find_cutting(w: Windows, params: ShearerParams) -> list[Segment]:
    """Steady cutting with both drums (see the module docstring)."""
    running = RUNNING_FRACTION * params.drum.speed
    torque = CUT_TORQUE_FRACTION * params.cutter_motor.rated_torque_drum
    still = ARM_STILL_RAD_S * WINDOW_S
    m = w.means
    with np.errstate(invalid="ignore"):
        mask = (_finite(m["v"], m["w_l"], m["w_r"], m["T_l"], m["T_r"], m["b_l"], m["b_r"])
                & (m["w_l"] > running) & (m["w_r"] > running)
                & (m["T_l"] > torque) & (m["T_r"] > torque)
                & (np.abs(m["v"]) >= CUT_MIN_SPEED)
                & _steady(m["b_l"], still) & _steady(m["b_r"], still))
    settle = round(CUT_SETTLE_S / WINDOW_S)
    segments = []
    for i0, i1 in runs(mask):
        a_i = min(i0 + settle, i1)
        ok = (i1 - a_i) * WINDOW_S >= CUT_MIN_S
        a, b = w.bounds(a_i, i1)
        direction = int(np.sign(np.nanmedian(m["v"][i0:i1])))
        segments.append(Segment("cutting", a, b, ok,
                                "" if ok else f"shorter than {CUT_MIN_S:g} s after settling",
                                direction=direction))
    return segments


def zero_windows(w: Windows, params: ShearerParams) -> NDArray[np.bool_]:
    """Windows with both drums stopped (no drum load: the arm gauges read their zero)."""
    stopped = STOPPED_FRACTION * params.drum.speed
    with np.errstate(invalid="ignore"):
        return (_finite(w.means["w_l"], w.means["w_r"])
                & (w.means["w_l"] < stopped) & (w.means["w_r"] < stopped))
