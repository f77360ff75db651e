"""`shearer report`: force statistics, pick failures and out-of-seam cutting of a shift.

One entry point, :func:`make_report` (what the CLI calls), over small modules:

- :mod:`report.revolutions`: the estimate cut into drum revolutions, synchronously
  averaged on drum angle (drum-order coefficients);
- :mod:`report.passes`: passes, drum roles, cutting and full-web revolutions;
- :mod:`report.signature`: what a lost pick does to the drum orders (cutting geometry);
- :mod:`report.motion`: the drum axes' motion along the face (feed wobble);
- :mod:`report.picks`, :mod:`report.seam`: the two detectors; :mod:`report.detect` runs
  both;
- :mod:`report.stats`: statistics per revolution, face bin, pass and shift;
- :mod:`report.scoring`: recall, precision, latency against a simulated log's truth;
- :mod:`report.figures`, :mod:`report.document`: PNG figures, HTML page;
- :mod:`report.errors`: :class:`ReportError` (exit code 3) and its kin;
- :mod:`report.batch`: many logs, one report each, resumable, in-process or on Dask
  (what `shearer batch` calls); :mod:`report.trend`: the set's tables and trend page.
"""

from __future__ import annotations

from .build import SCHEMA_VERSION, ReportOptions, ReportResult, make_report, output_paths
from .detect import EVENT_KINDS, ReportEvent
from .errors import (
    EstimateFormatError,
    NoCuttingError,
    ReportError,
    ReportInputError,
    ReportOutputExistsError,
    ReportUsageError,
)
from .picks import PickSettings
from .seam import SeamSettings

__all__ = [
    "EVENT_KINDS",
    "SCHEMA_VERSION",
    "EstimateFormatError",
    "NoCuttingError",
    "PickSettings",
    "ReportError",
    "ReportEvent",
    "ReportInputError",
    "ReportOptions",
    "ReportOutputExistsError",
    "ReportResult",
    "ReportUsageError",
    "SeamSettings",
    "make_report",
    "output_paths",
]
