"""Each channel's time base, checked before estimating: duplicates, dropouts, clock jumps.

The estimator times every sample by its MCAP log time: the recorder's clock, the one
clock all channels share (data.md: ``log_time`` is the sample time). ``header.stamp``
is the sensor's own stamp; in our logs it equals the log time. The reader returns a
channel's rows in log-time order, equal times in file order. What each kind of trouble
looks like through that, and what the estimator does about it:

* **Messages written out of order**: put back in order by the reader. Nothing is lost
  and nothing is reported.
* **Duplicated log times** (a sample recorded twice, or two samples stamped alike): the
  first in file order is kept, the others are dropped and counted
  (:func:`estimator.problem.build_problem` drops them; this module counts them).
* **A dropout** -- a channel silent for more than :data:`DROPOUT_S`: the estimator
  predicts through it with the channels it still has (prediction only where none is
  left, the ``gap`` column). Reported with channel, time and duration and recorded in
  the outputs (the ``dropout`` column and the ``dropouts`` metadata).
* **The recorder's clock set forward**: every channel silent at once -- a dropout of
  every channel.
* **The recorder's clock set back** by ``D``: the recording after the jump lands on log
  times the recording before it already holds, so after sorting the interval
  ``[T - D, T]`` interleaves two stretches of recording that no estimator can untangle.
  It shows as a channel holding far more samples than its rate allows
  (:data:`OVERLAP_FACTOR`, counted in bins of :data:`BIN_S`). Those samples (with one
  bin either side) are dropped -- the channel is a dropout there -- and the data after
  the jump is used. Data was lost: the estimate exits 4. Jumps back shorter than about
  one bin interleave too little to be seen.
* **header.stamp stepping away from the log time** by more than :data:`CLOCK_STEP_S`
  between consecutive samples (a sensor's clock jumped, or the recorder's did while the
  sensor's did not): reported with channel, time and size. The data is used: the
  estimator does not time samples by their stamps.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "BIN_S",
    "CLOCK_STEP_S",
    "DROPOUT_S",
    "OVERLAP_FACTOR",
    "ChannelTimes",
    "ClockJump",
    "TimeAudit",
    "TimeSpan",
    "audit_channel",
    "audit_log",
    "read_and_audit",
]

#: A channel silent for longer than this is a dropout [s].
DROPOUT_S = 0.5
#: A step of ``header.stamp - log_time`` between consecutive samples larger than this is
#: a clock jump [s].
CLOCK_STEP_S = 0.1
#: Bin width of the sample counts that reveal a clock set back [s].
BIN_S = 0.5
#: A bin holding more than ``OVERLAP_FACTOR * typical + 2`` samples holds two stretches
#: of recording.
OVERLAP_FACTOR = 1.5
#: At most this many clock jumps are kept per channel, and dropouts listed per channel
#: in the output metadata (all are counted; every dropout is flagged per step).
MAX_LISTED = 200

_NS = 1_000_000_000


@dataclass(frozen=True, slots=True)
class TimeSpan:
    """An interval of log time on one channel: ``[start_ns, end_ns)``.

    ``samples`` is the number of samples dropped in it (for overlaps).
    """

    topic: str
    start_ns: int
    end_ns: int
    samples: int = 0

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / _NS


@dataclass(frozen=True, slots=True)
class ClockJump:
    """``header.stamp - log_time`` of ``topic`` stepped by ``step_ns`` at ``log_time_ns``."""

    topic: str
    log_time_ns: int
    step_ns: int


@dataclass(slots=True)
class ChannelTimes:
    """What :func:`audit_channel` found on one channel."""

    topic: str
    samples: int = 0
    first_ns: int = 0
    last_ns: int = 0
    duplicates: int = 0
    dropouts: list[TimeSpan] = field(default_factory=list)
    n_dropouts: int = 0
    overlaps: list[TimeSpan] = field(default_factory=list)
    clock_jumps: list[ClockJump] = field(default_factory=list)
    n_clock_jumps: int = 0

    @property
    def overlap_samples(self) -> int:
        return sum(o.samples for o in self.overlaps)


class _Reader(Protocol):  # the part of formats.LogReader this module uses
    def read_columns(self, topic: str, fields: Sequence[str] | None = None,
                     start_ns: int | None = None, end_ns: int | None = None) -> Any: ...


def audit_channel(topic: str, t_ns: NDArray[np.int64],
                  stamp_ns: NDArray[np.int64] | None = None) -> ChannelTimes:
    """Check the log times (and stamps) of one channel, in the reader's order.

    Parameters
    ----------
    topic : str
        The channel.
    t_ns : numpy.ndarray of int64, shape (n,)
        Log times [ns], sorted (as :class:`formats.LogReader` returns them).
    stamp_ns : numpy.ndarray of int64, shape (n,), optional
        ``header.stamp`` of the same rows [ns].

    Returns
    -------
    ChannelTimes
    """
    t = np.asarray(t_ns, dtype=np.int64)
    out = ChannelTimes(topic, samples=int(t.size))
    if t.size == 0:
        return out
    out.first_ns, out.last_ns = int(t[0]), int(t[-1])
    if t.size < 2:
        return out
    d = np.diff(t)
    out.overlaps = _overlaps(topic, t)
    repeats = t[1:][d == 0]
    for o in out.overlaps:   # repeated times inside an overlap are part of it
        repeats = repeats[(repeats < o.start_ns) | (repeats >= o.end_ns)]
    out.duplicates = int(repeats.size)
    gaps = np.flatnonzero(d > round(DROPOUT_S * _NS))
    out.n_dropouts = int(gaps.size)
    out.dropouts = [TimeSpan(topic, int(t[i]), int(t[i + 1])) for i in gaps]
    if stamp_ns is not None:
        off = np.asarray(stamp_ns, dtype=np.int64) - t
        steps = np.flatnonzero(np.abs(np.diff(off)) > round(CLOCK_STEP_S * _NS))
        out.n_clock_jumps = int(steps.size)
        out.clock_jumps = [ClockJump(topic, int(t[i + 1]), int(off[i + 1] - off[i]))
                           for i in steps[:MAX_LISTED]]
    return out


def _overlaps(topic: str, t: NDArray[np.int64]) -> list[TimeSpan]:
    """Log-time intervals holding far more samples than the channel's rate allows."""
    width = round(BIN_S * _NS)
    b = (t - t[0]) // width                      # sorted: run lengths are the counts
    starts = np.r_[0, np.flatnonzero(np.diff(b)) + 1]
    bins, counts = b[starts], np.diff(np.r_[starts, b.size])
    if bins.size < 4:
        return []
    typical = float(np.median(counts[1:-1]))   # the first and last bins are partial
    if typical < 4:
        return []
    crowded = bins[counts > OVERLAP_FACTOR * typical + 2]
    if crowded.size == 0:
        return []
    spans: list[TimeSpan] = []
    # runs of consecutive crowded bins, widened by one bin either side
    breaks = np.flatnonzero(np.diff(crowded) > 1)
    for a, b in zip(np.r_[0, breaks + 1], np.r_[breaks, crowded.size - 1], strict=True):
        lo, hi = int(crowded[a]) - 1, int(crowded[b]) + 2
        n = int(counts[(bins >= lo) & (bins < hi)].sum())
        spans.append(TimeSpan(topic, int(t[0]) + lo * width, int(t[0]) + hi * width, n))
    return spans


def _stamp_fields(reader: _Reader, topic: str) -> list[str]:
    from formats.errors import FieldMissingError

    try:
        reader.read_columns(topic, ["header.stamp"], 0, 0)
    except FieldMissingError:
        return []
    return ["header.stamp.sec", "header.stamp.nanosec"]


def audit_log(reader: _Reader, topics: Iterable[str]) -> TimeAudit:
    """Audit every channel in ``topics`` (one read of its times and stamps each)."""
    return read_and_audit(reader, dict.fromkeys(topics, ()))[0]


#: What :func:`read_and_audit` read of each channel: field -> values, with
#: "log_time_ns", and the channel's message type under "msgtype".
ChannelData = dict[str, Any]


def read_and_audit(reader: _Reader, fields: Mapping[str, Sequence[str]]
                   ) -> tuple[TimeAudit, dict[str, ChannelData]]:
    """Audit every channel of ``fields`` and keep those of its fields, in one read each.

    Returns the audit and, per channel, ``{"log_time_ns": ..., field: ..., "msgtype":
    ...}`` holding every readable sample (the stamps are not kept).
    """
    channels: dict[str, ChannelTimes] = {}
    data: dict[str, ChannelData] = {}
    for topic, wanted in fields.items():
        stamps = _stamp_fields(reader, topic)
        cols = reader.read_columns(topic, [*wanted, *stamps])
        t = np.asarray(cols["log_time_ns"], dtype=np.int64)
        stamp = None
        if stamps:
            stamp = (np.asarray(cols["header.stamp.sec"], dtype=np.int64) * _NS
                     + np.asarray(cols["header.stamp.nanosec"], dtype=np.int64))
        channels[topic] = audit_channel(topic, t, stamp)
        if wanted:
            data[topic] = {"log_time_ns": t, "msgtype": cols.msgtype,
                           **{f: cols[f] for f in wanted}}
        del cols, t, stamp
    return TimeAudit(channels), data


@dataclass(slots=True)
class TimeAudit:
    """The audit of every channel the estimator reads (see the module docstring)."""

    channels: dict[str, ChannelTimes]

    def excluded(self, topic: str) -> list[tuple[int, int]]:
        """Log-time intervals whose samples of ``topic`` the estimator must not use."""
        ch = self.channels.get(topic)
        return [] if ch is None else [(o.start_ns, o.end_ns) for o in ch.overlaps]

    @property
    def duplicates(self) -> dict[str, int]:
        return {k: c.duplicates for k, c in self.channels.items() if c.duplicates}

    @property
    def overlap_samples(self) -> dict[str, int]:
        return {k: c.overlap_samples for k, c in self.channels.items() if c.overlaps}

    @property
    def lost_data(self) -> bool:
        """True if samples had to be dropped because the time base was broken."""
        return any(c.overlaps for c in self.channels.values())

    def dropouts(self) -> list[TimeSpan]:
        return sorted((d for c in self.channels.values() for d in c.dropouts),
                      key=lambda d: (d.start_ns, d.topic))

    def overlaps(self) -> list[TimeSpan]:
        return sorted((o for c in self.channels.values() for o in c.overlaps),
                      key=lambda o: (o.start_ns, o.topic))

    def clock_jumps(self) -> list[ClockJump]:
        return sorted((j for c in self.channels.values() for j in c.clock_jumps),
                      key=lambda j: (j.log_time_ns, j.topic))

    @property
    def start_ns(self) -> int:
        """The first log time of any audited channel (the origin of :meth:`describe`)."""
        firsts = [c.first_ns for c in self.channels.values() if c.samples]
        return min(firsts) if firsts else 0

    def describe(self, max_lines: int = 12) -> list[str]:
        """One line per finding, for people (times in seconds from :attr:`start_ns`)."""
        t_ref = self.start_ns

        def at(ns: int) -> str:
            return f"{(ns - t_ref) / _NS:.1f} s"

        lines: list[str] = []
        for topic, c in sorted(self.channels.items()):
            if c.duplicates:
                lines.append(f"{topic}: {c.duplicates} samples with a duplicated log time "
                             "dropped (the first of each kept)")
        for group in _grouped(self.overlaps()):
            a, b = min(o.start_ns for o in group), max(o.end_ns for o in group)
            n = sum(o.samples for o in group)
            back = max((b - a) / _NS - 2 * BIN_S, BIN_S)   # less the margins
            lines.append(
                f"{self._names(group)}: time went backwards (a clock set back by about "
                f"{back:.1f} s): log times {at(a)} to {at(b)} hold two stretches of "
                f"recording; their {n} samples were dropped (data lost), the data after "
                "them is used")
        dropouts = _grouped(self.dropouts())
        for group in dropouts[:max_lines]:
            a, b = group[0].start_ns, group[0].end_ns   # the earliest-starting channel's
            every = len({d.topic for d in group}) == len(self.channels)
            why = ("every channel: a recording gap, or the clock jumped forward; prediction "
                   "only" if every else "prediction from the other channels")
            lines.append(f"{self._names(group)}: no data for {(b - a) / _NS:.1f} s from "
                         f"{at(a)} (dropout; {why})")
        if len(dropouts) > max_lines:
            lines.append(f"... and {len(dropouts) - max_lines} more dropouts (every one "
                         "flagged in the output column 'dropout'; metadata 'dropouts' lists "
                         f"up to {MAX_LISTED} a channel)")
        for topic, c in sorted(self.channels.items()):
            if c.n_clock_jumps:
                j = c.clock_jumps[0]
                more = f" ({c.n_clock_jumps} such steps)" if c.n_clock_jumps > 1 else ""
                lines.append(
                    f"{topic}: header.stamp steps by {j.step_ns / _NS:+.3f} s against the "
                    f"log time at {at(j.log_time_ns)}{more} (a clock jump); samples are timed "
                    "by log time and used")
        return lines

    def _names(self, group: Sequence[TimeSpan]) -> str:
        topics = sorted({g.topic for g in group})
        return "all channels" if len(topics) == len(self.channels) > 1 else ", ".join(topics)

    def metadata(self) -> dict[str, str]:
        """JSON metadata for the outputs (times in ns, and in s from :attr:`start_ns`)."""
        t0_ns = self.start_ns

        def span(s: TimeSpan) -> dict[str, Any]:
            return {"channel": s.topic, "start_ns": s.start_ns, "end_ns": s.end_ns,
                    "start_s": round((s.start_ns - t0_ns) / _NS, 3),
                    "duration_s": round(s.duration_s, 3), **({"samples": s.samples}
                                                             if s.samples else {})}

        return {
            "dropouts": json.dumps([span(d) for c in self.channels.values()
                                    for d in c.dropouts[:MAX_LISTED]]),
            "dropout_counts": json.dumps({k: c.n_dropouts for k, c in self.channels.items()
                                          if c.n_dropouts}),
            "clock_overlaps": json.dumps([span(o) for o in self.overlaps()]),
            "clock_jumps": json.dumps([
                {"channel": j.topic, "log_time_ns": j.log_time_ns,
                 "start_s": round((j.log_time_ns - t0_ns) / _NS, 3),
                 "step_s": round(j.step_ns / _NS, 6)} for j in self.clock_jumps()]),
            "duplicates": json.dumps(self.duplicates),
        }


def _grouped(spans: Sequence[TimeSpan]) -> list[list[TimeSpan]]:
    """Spans of different channels that cover mostly the same time, together.

    A span joins a group if at least half of it, or of the group's first span, lies in
    that first span's interval (channels at different rates see one event with edges
    a few samples or a bin apart).
    """
    groups: list[list[TimeSpan]] = []
    open_groups: list[list[TimeSpan]] = []    # those whose first span may still overlap
    for s in sorted(spans, key=lambda x: (x.start_ns, x.topic)):
        open_groups = [g for g in open_groups if g[0].end_ns > s.start_ns]
        for g in open_groups:
            a, b = g[0].start_ns, g[0].end_ns
            common = min(b, s.end_ns) - max(a, s.start_ns)
            if common > 0 and 2 * common >= min(b - a, s.end_ns - s.start_ns):
                g.append(s)
                break
        else:
            groups.append([s])
            open_groups.append(groups[-1])
    return groups


def mask_steps(spans: Sequence[TimeSpan], bits: Mapping[str, int],
               t_ns: NDArray[np.int64]) -> NDArray[np.int32]:
    """Bitmask per step time: bit ``bits[topic]`` set where ``topic`` is in a span.

    ``O(n log m)`` for ``n`` steps and ``m`` spans: a long shift may hold thousands.
    """
    out = np.zeros(t_ns.shape, dtype=np.int32)
    by_topic: dict[str, list[TimeSpan]] = {}
    for s in spans:
        by_topic.setdefault(s.topic, []).append(s)
    for topic, group in by_topic.items():
        group.sort(key=lambda x: x.start_ns)
        starts = np.array([g.start_ns for g in group], dtype=np.int64)
        # spans of one channel may overlap (a dropout inside a clock overlap): the
        # running maximum of the ends covers every span that started before t
        ends = np.maximum.accumulate(np.array([g.end_ns for g in group], dtype=np.int64))
        k = np.searchsorted(starts, t_ns, side="right") - 1
        inside = (k >= 0) & (t_ns < ends[np.maximum(k, 0)])
        out[inside] |= np.int32(1 << bits[topic])
    return out
