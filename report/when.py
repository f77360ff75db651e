"""Times as the mine reads them: dated ISO 8601 in the mine's time zone.

The log's times are UTC nanoseconds; the report keeps them (``*_time_ns``) and adds the
same instant as an ISO 8601 string with the zone's offset (``*_time``), in the zone
``--tz`` names (an IANA name such as ``Australia/Brisbane``) or, without it, the
machine's local zone. A night shift that crosses midnight then reads with its dates.
"""

from __future__ import annotations

import datetime as _dt
import os
from pathlib import Path
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

from .errors import ReportUsageError

__all__ = ["iso", "local_zone", "resolve_zone", "table_time", "zone_label"]

_ZONEINFO_DIRS = ("/usr/share/zoneinfo/", "/usr/lib/zoneinfo/", "/usr/share/lib/zoneinfo/")


def local_zone() -> _dt.tzinfo:
    """The machine's local zone: ``$TZ``, else what ``/etc/localtime`` points to, else UTC.

    A named zone (not just today's offset), so the offsets of a shift across a change to
    or from daylight saving time are right.
    """
    name = os.environ.get("TZ", "").lstrip(":")
    if name:
        try:
            return ZoneInfo(name)
        except (ZoneInfoNotFoundError, ValueError):
            pass
    link = Path("/etc/localtime")
    try:
        target = str(link.resolve())
    except OSError:
        target = ""
    for base in _ZONEINFO_DIRS:
        if target.startswith(base):
            try:
                return ZoneInfo(target[len(base):])
            except (ZoneInfoNotFoundError, ValueError):
                break
    if link.is_file():
        with link.open("rb") as fh:
            try:
                return ZoneInfo.from_file(fh, key="localtime")
            except ValueError:
                pass
    return _dt.UTC


def resolve_zone(name: str | None) -> _dt.tzinfo:
    """``--tz``: an IANA zone name, ``UTC``, or None for the machine's local zone."""
    if name is None or name == "local":
        return local_zone()
    if name.upper() in ("UTC", "Z"):
        return _dt.UTC
    try:
        return ZoneInfo(name)
    except (ZoneInfoNotFoundError, ValueError) as err:
        raise ReportUsageError(f"--tz: unknown time zone {name!r} (an IANA name such as "
                               "Europe/Warsaw or Australia/Brisbane, or UTC)") from err


def zone_label(tz: _dt.tzinfo) -> str:
    """The zone's name as the report prints it (``Europe/Warsaw``, ``UTC``)."""
    key = getattr(tz, "key", None)
    if key:
        return str(key)
    return "UTC" if tz is _dt.UTC else str(tz)


def _dt_of(t_ns: int, tz: _dt.tzinfo) -> _dt.datetime:
    base = _dt.datetime.fromtimestamp(t_ns // 1_000_000_000, tz=_dt.UTC)
    return (base + _dt.timedelta(microseconds=(t_ns % 1_000_000_000) // 1000)).astimezone(tz)


def iso(t_ns: int | None, tz: _dt.tzinfo) -> str | None:
    """ISO 8601 with milliseconds and the zone's offset (``2026-01-05T07:00:56.580+01:00``)."""
    if t_ns is None:
        return None
    return _dt_of(int(t_ns), tz).isoformat(timespec="milliseconds")


def table_time(t_ns: int | None, tz: _dt.tzinfo) -> str:
    """A table cell: the date and the time to the second (``2026-01-05 07:00:56``).

    The zone is named in the column heading; an open end reads ``open``.
    """
    if t_ns is None:
        return "open"
    return _dt_of(int(t_ns), tz).strftime("%Y-%m-%d %H:%M:%S")
