"""Places on the face as the mine names them: metres from the maingate and shield numbers.

The estimate's ``face_position_m`` is the haulage odometry, zero where the log starts.
Underground, a place on the face is its distance from the maingate and the number of the
shield (roof support) in front of it, counted from the maingate: shield ``k`` stands over
``[(k - 1) p, k p)`` for the face's shield pitch ``p``. :class:`FaceFrame` turns one into
the other: its origin is the maingate distance at odometry zero, taken from

- ``--face-origin`` (metres, or ``shield:N``: the machine at shield N at the log's start);
- else the log's own position system (``/face_position``, distance from the maingate);
- else none: positions stay odometry from the log's start, and the report says so.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from .errors import ReportUsageError

__all__ = ["FaceFrame", "parse_face_origin"]

OriginSource = Literal["option", "log", "none"]


@dataclass(frozen=True, slots=True)
class FaceFrame:
    """Odometry to metres from the maingate and shield numbers."""

    #: maingate distance of odometry zero [m] (0 with ``source == "none"``)
    origin_m: float
    #: where the origin came from: ``--face-origin``, the log's position system, or none
    source: OriginSource
    #: shield pitch [m] and number of shields of the face (the parameter file's [seam])
    shield_pitch_m: float
    shields: int
    #: how ``--face-origin`` was given (``"104.5"`` or ``"shield:60"``), else None
    given: str | None = None

    @property
    def known(self) -> bool:
        """Whether positions are from the maingate (else odometry from the log's start)."""
        return self.source != "none"

    def from_maingate(self, odometry_m: float) -> float:
        return float(odometry_m) + self.origin_m

    def shield(self, odometry_m: float | None) -> int | None:
        """The shield number over the machine at that odometry (None: frame unknown)."""
        if odometry_m is None or not self.known or not math.isfinite(odometry_m):
            return None
        k = math.floor(self.from_maingate(odometry_m) / self.shield_pitch_m) + 1
        return min(max(k, 1), self.shields)

    def axis_label(self) -> str:
        """What a plot's face axis shows."""
        if self.known:
            return "distance from the maingate [m]"
        return "machine position (odometry from the log's start) [m]"

    def describe(self) -> str:
        """One sentence: which origin the report used."""
        if self.source == "option":
            return (f"Face positions from the maingate, origin given with --face-origin "
                    f"{self.given} ({self.origin_m:.2f} m at the log's start); shields of "
                    f"{self.shield_pitch_m:.2f} m numbered from the maingate.")
        if self.source == "log":
            return (f"Face positions from the maingate, as the log's position system gives "
                    f"them ({self.origin_m:.2f} m at the log's start); shields of "
                    f"{self.shield_pitch_m:.2f} m numbered from the maingate.")
        return ("Face positions are odometry from the log's start: the log has no position "
                "from the maingate (give it with --face-origin METRES or shield:N).")

    def place(self, odometry_m: float | None) -> str:
        """A table cell: ``104.7 m (shield 60)`` or ``4.8 m (odometry)``."""
        if odometry_m is None:
            return "-"
        if not self.known:
            return f"{odometry_m:.1f} m (odometry)"
        return f"{self.from_maingate(odometry_m):.1f} m (shield {self.shield(odometry_m)})"

    def span(self, a_m: float | None, b_m: float | None) -> str:
        """A table cell for a stretch of face, ``b_m`` None while it is open."""
        if a_m is None:
            return "-"
        if b_m is None:
            return self.place(a_m) + ", open"
        if not self.known:
            return f"{a_m:.1f}-{b_m:.1f} m (odometry)"
        lo, hi = sorted((a_m, b_m))
        s_lo, s_hi = sorted((self.shield(lo) or 0, self.shield(hi) or 0))
        shields = f"shield {s_lo}" if s_lo == s_hi else f"shields {s_lo}-{s_hi}"
        return (f"{self.from_maingate(a_m):.1f}-{self.from_maingate(b_m):.1f} m "
                f"({shields})")

    def to_json(self) -> dict[str, Any]:
        return {"origin_m": round(self.origin_m, 3), "source": self.source,
                "given": self.given, "shield_pitch_m": self.shield_pitch_m,
                "shields": self.shields, "description": self.describe()}


_SHIELD = re.compile(r"^\s*shield\s*[:=]?\s*(\d+)\s*$", re.IGNORECASE)


def parse_face_origin(value: str, shield_pitch_m: float, shields: int) -> float:
    """``--face-origin``: metres from the maingate, or ``shield:N``, at the log's start.

    ``shield:N`` puts the machine at the middle of shield N.
    """
    m = _SHIELD.match(value)
    if m:
        n = int(m.group(1))
        if not 1 <= n <= shields:
            raise ReportUsageError(f"--face-origin: shield {n} is not on the face (shields "
                                   f"1-{shields})")
        return (n - 0.5) * shield_pitch_m
    try:
        metres = float(value)
    except ValueError:
        raise ReportUsageError(f"--face-origin: {value!r} is neither metres from the "
                               "maingate nor shield:N") from None
    length = shields * shield_pitch_m
    if not (math.isfinite(metres) and 0.0 <= metres <= length):
        raise ReportUsageError(f"--face-origin: {value} m is off the face (0 to "
                               f"{length:.1f} m from the maingate)")
    return metres


def origin_from_log(odometry_t_ns: NDArray[np.int64], odometry_m: NDArray[np.float64],
                    maingate_t_ns: NDArray[np.int64],
                    maingate_m: NDArray[np.float64]) -> float | None:
    """The maingate distance of odometry zero, from the log's position system.

    The median over the log of the position system less the odometry at the same
    times: robust to the odd bad reading and to the position system's shield-sized steps.
    """
    ok = np.isfinite(maingate_m)
    if ok.sum() < 1 or odometry_t_ns.size < 2:
        return None
    odo = np.interp(maingate_t_ns[ok].astype(np.float64), odometry_t_ns.astype(np.float64),
                    odometry_m)
    return float(np.median(maingate_m[ok] - odo))
