"""Reading what the report works on: the estimate table and, if there is one, its log.

The estimate (``shearer estimate``'s Parquet: one row per estimator step) is all the
detectors need. The log adds the arm angles and the chassis pitch (the drum axes'
motion, :mod:`report.motion`) and, for a simulated log, the ground truth the report
scores itself against (``shearer.truth`` metadata, never read by a detector).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import NDArray

from .errors import EstimateFormatError, ReportInputError
from .motion import ArmSignals

__all__ = ["Estimate", "LogExtras", "read_estimate", "read_log_extras"]

FORCE_COLUMNS = ("F_nl", "F_nr", "F_xl", "F_xr", "F_yl", "F_yr", "T_cl", "T_cr")
REQUIRED = ("log_time_ns", *FORCE_COLUMNS, "theta_dl", "theta_dr", "face_position_m", "gap")


@dataclass(frozen=True, slots=True)
class Estimate:
    """The estimate table (arrays of shape ``(N,)``, one row per estimator step)."""

    path: Path
    t_ns: NDArray[np.int64]
    forces: dict[str, NDArray[np.float64]]
    theta_left: NDArray[np.float64]
    theta_right: NDArray[np.float64]
    face_m: NDArray[np.float64]
    gap: NDArray[np.bool_]
    metadata: dict[str, str]

    @property
    def n(self) -> int:
        return int(self.t_ns.shape[0])

    @property
    def source_log(self) -> str | None:
        return self.metadata.get("source_log") or None


@dataclass(frozen=True, slots=True)
class LogExtras:
    """What the report takes from the log besides the estimate."""

    path: Path
    arms: ArmSignals | None
    truth_events: list[dict[str, Any]] | None
    scenario: dict[str, Any] = field(default_factory=dict)
    #: the log's position system (``/face_position``): times [ns] and metres from the
    #: maingate; None when the log has only odometry
    maingate: tuple[NDArray[np.int64], NDArray[np.float64]] | None = None
    #: the log's odometry (``/haulage`` ``face_position_m``) at the same clock
    odometry: tuple[NDArray[np.int64], NDArray[np.float64]] | None = None


def read_estimate(path: Path) -> Estimate:
    """Read an estimate Parquet file.

    Raises
    ------
    ReportInputError
        The file is missing, a directory or unreadable.
    EstimateFormatError
        It is not Parquet, or misses a column of the estimate.
    """
    if not path.exists():
        raise ReportInputError(f"{path}: no such file")
    if path.is_dir():
        raise ReportInputError(f"{path}: is a directory, expected an estimate (.parquet) "
                               "or a shift log (.mcap)")
    # opened here, not by Arrow: Arrow takes a path for UTF-8, and a file name need not
    # be (a byte that is not UTF-8 is a lone surrogate in a Python str)
    try:
        with open(path, "rb") as f:
            return _read_estimate(path, f)
    except OSError as err:
        raise ReportInputError(f"{path}: cannot read ({err.strerror or err})") from err


def _read_estimate(path: Path, f: Any) -> Estimate:
    try:
        pf = pq.ParquetFile(f)
    except (pa.ArrowInvalid, OSError) as err:
        raise EstimateFormatError(f"{path}: not a Parquet file ({err})") from err
    names = set(pf.schema_arrow.names)
    missing = [c for c in REQUIRED if c not in names]
    if missing:
        raise EstimateFormatError(
            f"{path}: not a shearer estimate: missing column{'s' if len(missing) > 1 else ''} "
            f"{', '.join(missing[:4])}{' ...' if len(missing) > 4 else ''}")
    try:
        table = pf.read(columns=list(REQUIRED))
    except (pa.ArrowInvalid, OSError) as err:
        raise EstimateFormatError(f"{path}: cannot read the estimate ({err})") from err
    raw_meta = pf.schema_arrow.metadata or {}
    metadata = {k.decode(errors="replace"): v.decode(errors="replace")
                for k, v in raw_meta.items()}

    def col(name: str, dtype: type) -> NDArray[Any]:
        try:
            return np.asarray(_numpy(table.column(name)), dtype=dtype)
        except (pa.ArrowInvalid, pa.ArrowNotImplementedError, KeyError, TypeError) as err:
            raise EstimateFormatError(f"{path}: column {name}: {err}") from err

    t = col("log_time_ns", np.int64)
    if t.size and np.any(np.diff(t) <= 0):
        raise EstimateFormatError(f"{path}: log_time_ns is not increasing")
    forces = {c: col(c, np.float64) for c in FORCE_COLUMNS}
    est = Estimate(path, t, forces, col("theta_dl", np.float64), col("theta_dr", np.float64),
                   col("face_position_m", np.float64), col("gap", np.bool_), metadata)
    bad = [c for c, v in forces.items() if v.size and not np.isfinite(v).any()]
    if bad:
        raise EstimateFormatError(f"{path}: column {bad[0]} holds no finite value")
    return est


_NUMPY_OF = {pa.int8(): np.int8, pa.int16(): np.int16, pa.int32(): np.int32,
             pa.int64(): np.int64, pa.float32(): np.float32, pa.float64(): np.float64}


def _numpy(column: pa.ChunkedArray) -> NDArray[Any]:
    """A numeric column as NumPy, nulls as NaN (0 for integers).

    Straight from the Arrow buffer: pyarrow's own ``to_numpy`` imports pandas, which
    costs seconds for nothing here.
    """
    import pyarrow.compute as pc

    arr = column.combine_chunks()
    if pa.types.is_boolean(arr.type):
        arr = pc.cast(arr, pa.int8())
    if arr.null_count:
        arr = pc.fill_null(arr, float("nan") if pa.types.is_floating(arr.type) else 0)
    dtype = np.dtype(_NUMPY_OF[arr.type])
    return np.frombuffer(arr.buffers()[1], dtype=dtype, count=len(arr),
                         offset=arr.offset * dtype.itemsize)


def read_log_extras(path: Path) -> LogExtras:
    """Arm angles, pitch and (simulated logs only) the truth events of a shift log.

    Raises the errors of :mod:`formats.errors` for an unreadable log.
    """
    from formats import LogReader
    from formats.errors import ChannelNotFoundError, FieldMissingError

    with LogReader(path, allow_damaged=True) as reader:
        arms: ArmSignals | None = None
        try:
            hyd = reader.read_columns("/hydraulics", ["arm_angle_left_rad",
                                                      "arm_angle_right_rad"])
            inc = reader.read_columns("/inclinometer", ["pitch_rad"])
            if len(hyd.log_time_ns) > 1 and len(inc.log_time_ns) > 1:
                arms = ArmSignals(np.asarray(hyd.log_time_ns, dtype=np.int64),
                                  np.asarray(hyd["arm_angle_left_rad"], dtype=float),
                                  np.asarray(hyd["arm_angle_right_rad"], dtype=float),
                                  np.asarray(inc.log_time_ns, dtype=np.int64),
                                  np.asarray(inc["pitch_rad"], dtype=float))
        except (ChannelNotFoundError, FieldMissingError):
            arms = None
        maingate = _series(reader, "/face_position", "maingate_distance_m")
        odometry = _series(reader, "/haulage", "face_position_m")
        meta = reader.metadata
    truth: list[dict[str, Any]] | None = None
    raw = meta.get("shearer.truth", {}).get("events")
    if raw is not None:
        try:
            parsed = json.loads(raw)
        except json.JSONDecodeError as err:
            raise ReportInputError(f"{path}: shearer.truth events are not JSON ({err})") from err
        if isinstance(parsed, list):
            truth = [e for e in parsed if isinstance(e, dict)]
    return LogExtras(path, arms, truth, typed_metadata(meta.get("shearer.scenario", {})),
                     maingate, odometry)


def _series(reader: Any, topic: str, name: str) -> tuple[NDArray[np.int64],
                                                          NDArray[np.float64]] | None:
    from formats.errors import ChannelNotFoundError, FieldMissingError

    try:
        cols = reader.read_columns(topic, [name])
    except (ChannelNotFoundError, FieldMissingError):
        return None
    if len(cols.log_time_ns) < 1:
        return None
    return (np.asarray(cols.log_time_ns, dtype=np.int64),
            np.asarray(cols[name], dtype=np.float64))


_INT = re.compile(r"^[+-]?\d+$")
_FLOAT = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


def typed_metadata(raw: dict[str, str]) -> dict[str, Any]:
    """MCAP metadata (strings only) with its numbers as numbers.

    ``"7"`` becomes 7 and ``"180.0"`` 180.0; everything else (names, ISO times) stays a
    string. ``name`` is always a string, whatever it looks like.
    """
    out: dict[str, Any] = {}
    for k, v in raw.items():
        if k != "name" and _INT.match(v):
            out[k] = int(v)
        elif k != "name" and _FLOAT.match(v):
            out[k] = float(v)
        else:
            out[k] = v
    return out
