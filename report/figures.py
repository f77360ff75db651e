"""The report's figures, as PNG bytes (matplotlib, Agg backend, no display needed).

- :func:`angle_figure`: forces against drum angle over many revolutions with the healthy
  synchronous average (the paper's Fig. 9 in the drum-angle domain), and the average
  after a lost pick when there is one;
- :func:`face_figure`: torque, vertical force and specific energy along the face, per
  pass, with the events marked;
- :func:`timeline_figure`: the shift: face position against time with the passes, and
  the events of each drum;
- :func:`spectrum_figure`: drum-order spectrum before and after a pick failure;
- :func:`evidence_figure`: the detectors' statistics against time with their thresholds.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .detect import Detections, ReportEvent
from .inputs import Estimate
from .passes import Pass, RevolutionRoles
from .quality import TimeWindow
from .revolutions import FORCES_OF, Revolutions
from .stats import RevolutionStats
from .when import zone_label
from .where import FaceFrame

__all__ = ["MIN_ANGLE_REVS", "angle_figure", "angle_revolutions", "evidence_figure",
           "face_figure", "spectrum_figure", "timeline_figure"]

DRUM_COLOURS = {"left": "#1f77b4", "right": "#d62728"}
CONTACT_COLOURS = {"roof": "#8c564b", "floor": "#2ca02c"}
PICK_COLOUR = "#9467bd"
WINDOW_COLOURS = {"dropout": "0.45", "diverged": "#d62728"}
WINDOW_LABELS = {"dropout": "sensor dropout (prediction only)", "diverged": "estimator diverged"}
_RC = {"font.size": 10, "axes.titlesize": 11, "axes.labelsize": 10, "legend.fontsize": 9,
       "xtick.labelsize": 9, "ytick.labelsize": 9, "axes.grid": True, "grid.alpha": 0.3}


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    _plt().close(fig)
    return buf.getvalue()


#: Fewest revolutions the forces-against-angle figure draws: below it, the figure says
#: so instead of showing empty panels (a synchronous average of fewer turns is noise).
MIN_ANGLE_REVS = 5

_NS_PER_DAY = 86_400e9


def _dates(t_ns: NDArray[np.int64] | int) -> Any:
    """Log times [ns, UTC] as matplotlib date numbers (days since its epoch)."""
    import matplotlib.dates as mdates

    t0 = float(mdates.date2num(np.datetime64(0, "ns")))  # type: ignore[no-untyped-call]
    return t0 + np.asarray(t_ns, dtype=np.float64) / _NS_PER_DAY


def _time_axis(ax: Any, tz: Any) -> None:
    """Dated local times on ``ax``'s x axis (ISO order: 2026-01-05, 06:30)."""
    import matplotlib.dates as mdates

    class Dated(mdates.ConciseDateFormatter):  # type: ignore[misc]
        def format_ticks(self, values: Any) -> list[str]:
            # a tick at local midnight carries the new date: a night shift reads right
            labels: list[str] = list(super().format_ticks(values))  # type: ignore[no-untyped-call]
            for i, v in enumerate(values):
                t = mdates.num2date(v, tz=tz)  # type: ignore[no-untyped-call]
                if (t.hour, t.minute, t.second) == (0, 0, 0) and "-" not in labels[i]:
                    labels[i] = f"{labels[i]}\n{t:%Y-%m-%d}"
            return labels

    loc = mdates.AutoDateLocator(tz=tz, minticks=4, maxticks=10)  # type: ignore[no-untyped-call]
    fmt = Dated(  # type: ignore[no-untyped-call]
        loc, tz=tz, formats=["%Y", "%Y-%m", "%m-%d", "%H:%M", "%H:%M", "%H:%M:%S"],
        zero_formats=["", "%Y", "%Y-%m", "%Y-%m-%d", "%H:%M", "%H:%M"],
        offset_formats=["", "%Y", "%Y-%m", "%Y-%m-%d", "%Y-%m-%d", "%Y-%m-%d %H:%M"])
    ax.xaxis.set_major_locator(loc)
    ax.xaxis.set_major_formatter(fmt)
    ax.set_xlabel(f"time ({zone_label(tz)})")


def _shield_axis(ax: Any, frame: FaceFrame, which: str = "x") -> None:
    """A second axis with the shield numbers over a face axis in metres from the maingate."""
    if not frame.known:
        return
    p = frame.shield_pitch_m

    def fwd(m: Any) -> Any:
        return np.asarray(m) / p + 0.5

    def back(k: Any) -> Any:
        return (np.asarray(k) - 0.5) * p

    if which == "x":
        sec = ax.secondary_xaxis("top", functions=(fwd, back))
        sec.set_xlabel("shield", fontsize=9)
    else:
        sec = ax.secondary_yaxis("right", functions=(fwd, back))
        sec.set_ylabel("shield")
    from matplotlib.ticker import MaxNLocator

    (sec.xaxis if which == "x" else sec.yaxis).set_major_locator(
        MaxNLocator(nbins=8, integer=True))


def _windows(revs: Revolutions, roles: RevolutionRoles, event: ReportEvent | None,
             n_revs: int) -> tuple[NDArray[np.int64], NDArray[np.int64], str, str]:
    """Revolutions to compare and their labels for an event (or none)."""
    if event is None:
        ok = np.flatnonzero(roles.steady)
        mid = ok[len(ok) // 2:len(ok) // 2 + n_revs]
        return mid, ok[:0], f"synchronous average ({mid.size} rev.)", ""
    k = int(np.searchsorted(revs.t_start_ns, event.start_time_ns))
    if event.kind == "pick_failure":
        ok = np.flatnonzero(roles.steady)
        before, after = ok[ok < k][-n_revs:], ok[ok > k][:n_revs]
        return (before, after, f"before the loss ({before.size} rev.)",
                f"after the loss ({after.size} rev.)")
    ok = np.flatnonzero(roles.cutting)
    end = (int(np.searchsorted(revs.t_end_ns, event.end_time_ns)) if event.end_time_ns
           is not None else revs.n)
    before = ok[ok < k - 3][-n_revs:]
    during = ok[(ok >= k) & (ok <= end)][:n_revs]
    return (before, during, f"in coal, before ({before.size} rev.)",
            f"{event.extra['contact']} contact ({during.size} rev.)")


def angle_revolutions(revs: Revolutions, roles: RevolutionRoles, event: ReportEvent | None,
                      n_revs: int = 40) -> int:
    """How many reference revolutions :func:`angle_figure` averages (for its caption)."""
    return int(_windows(revs, roles, event, n_revs)[0].size)


def _not_enough(title: str, text: str) -> bytes:
    """A figure that says why it has nothing to show, rather than empty panels."""
    plt = _plt()
    with plt.rc_context(_RC):
        fig, ax = plt.subplots(figsize=(9.5, 1.8))
        ax.set_axis_off()
        ax.set_title(title)
        ax.text(0.5, 0.45, text, ha="center", va="center", fontsize=11, wrap=True,
                transform=ax.transAxes)
        return _png(fig)


def angle_figure(est: Estimate, revs: Revolutions, roles: RevolutionRoles,
                 event: ReportEvent | None, *, n_revs: int = 40) -> bytes:
    """Forces of one drum against its angle over up to ``n_revs`` revolutions.

    Grey: single revolutions of the reference window; black: their synchronous average;
    coloured: the average after a lost pick, or during an out-of-seam episode. With
    fewer than :data:`MIN_ANGLE_REVS` reference revolutions it says so instead.
    """
    plt = _plt()
    drum = revs.drum
    names = FORCES_OF[drum]
    theta = est.theta_left if drum == "left" else est.theta_right
    ref, cmp_, ref_label, cmp_label = _windows(revs, roles, event, n_revs)
    if ref.size < MIN_ANGLE_REVS:
        return _not_enough(f"{drum.capitalize()} drum: forces against drum angle",
                           f"Not enough steady revolutions to draw: {ref.size} "
                           f"(at least {MIN_ANGLE_REVS} needed; steady = full web, working "
                           "speed, steady torque).")
    colour_cmp = (PICK_COLOUR if event is None or event.kind == "pick_failure"
                  else CONTACT_COLOURS[str(event.extra["contact"])])
    bins = np.linspace(0.0, 2.0 * math.pi, 73)
    centres = np.degrees(0.5 * (bins[1:] + bins[:-1]))
    with plt.rc_context(_RC):
        fig, axes = plt.subplots(3, 1, figsize=(9.5, 8.2), sharex=True)
        for ax, q, unit in zip(axes, ("T_c", "F_x", "F_y"), ("kN m", "kN", "kN"), strict=True):
            col = est.forces[names[q]]
            for i in ref:
                rr = np.arange(revs.first[i], revs.last[i] + 1)
                tt = np.degrees(np.mod(theta[rr], 2.0 * math.pi))
                order = np.argsort(tt)
                ax.plot(tt[order], col[rr][order] * 1e-3, color="0.78", lw=0.5, zorder=1)
            for sel, colour, text in ((ref, "k", ref_label), (cmp_, colour_cmp, cmp_label)):
                if sel.size == 0:
                    continue
                rows = np.concatenate([np.arange(revs.first[i], revs.last[i] + 1) for i in sel])
                th = np.mod(theta[rows], 2.0 * math.pi)
                idx = np.clip(np.digitize(th, bins) - 1, 0, len(centres) - 1)
                sums = np.bincount(idx, weights=col[rows] * 1e-3, minlength=len(centres))
                cnt = np.bincount(idx, minlength=len(centres))
                avg = np.where(cnt > 0, sums / np.maximum(cnt, 1), np.nan)
                ax.plot(centres, avg, color=colour, lw=2.2, label=text, zorder=3)
            ax.set_ylabel(f"{names[q]} [{unit}]")
        axes[0].plot([], [], color="0.78", lw=0.8, label="single revolutions (reference)")
        axes[0].legend(loc="best", framealpha=0.9)
        axes[-1].set_xlabel(f"drum angle theta_d{drum[0]} (reference pick from +x) [deg]")
        axes[-1].set_xlim(0, 360)
        axes[-1].set_xticks(range(0, 361, 45))
        title = f"{drum.capitalize()} drum: forces against drum angle"
        if event is not None and event.kind == "pick_failure":
            title += (f", before and after the loss of pick {event.extra['pick_index']}"
                      f" ({math.degrees(float(event.extra['pick_angle_rad'])):.0f} deg)")
        elif event is not None:
            title += f", coal against {event.extra['contact']} rock"
        fig.suptitle(title, y=0.995)
        fig.tight_layout()
        return _png(fig)


def _smooth(x: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """Centred moving mean over ``n`` values (fewer at the ends, NaN ignored)."""
    if x.size < 2 or n <= 1:
        return x
    k = np.ones(min(n, x.size))  # np.convolve "same" returns max(len) values
    good = np.isfinite(x)
    num = np.convolve(np.where(good, x, 0.0), k, mode="same")
    den = np.convolve(good.astype(float), k, mode="same")
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / den, np.nan)


def _event_lanes(ax: Any, events: Sequence[ReportEvent], where: str,
                 origin_m: float = 0.0) -> None:
    """One lane per drum: out-of-seam episodes as bars, lost picks as triangles.

    ``where`` is ``"face"`` (x = odometry plus ``origin_m``) or ``"time"`` (x = date
    number, :func:`_dates`). Labels of events close together are staggered.
    """
    lanes = {"left": 1.0, "right": 0.0}
    last_label: dict[str, float] = {}
    lim = ax.get_xlim()
    near = 0.04 * abs(lim[1] - lim[0]) if lim[1] != lim[0] else 1.0
    stagger: dict[str, int] = {}
    for e in sorted(events, key=lambda e: e.start_time_ns):
        y = lanes[e.drum]
        if where == "face":
            a = e.face_start_m + origin_m
            b = (e.face_end_m if e.face_end_m is not None else e.face_start_m) + origin_m
        else:
            a = float(_dates(e.start_time_ns))
            end = e.end_time_ns if e.end_time_ns is not None else e.start_time_ns
            b = float(_dates(end))
        lo, hi = min(a, b), max(a, b)
        if e.kind == "out_of_seam":
            ax.barh(y, max(hi - lo, near * 0.05), left=lo, height=0.5,
                    color=CONTACT_COLOURS[str(e.extra["contact"])], alpha=0.85)
        else:
            ax.plot([a], [y], marker="v", ms=9, color=PICK_COLOUR, ls="none")
            k = stagger.get(e.drum, 0) + 1 if abs(a - last_label.get(e.drum, -1e30)) < near else 0
            stagger[e.drum] = k
            last_label[e.drum] = a
            ax.annotate(f"pick {e.extra['pick_index']}", (a, y), xytext=(4, 6 - 9 * (k % 3)),
                        textcoords="offset points", fontsize=8, color=PICK_COLOUR)
    ax.set_yticks([0, 1], ["right drum", "left drum"])
    ax.set_ylim(-0.6, 1.6)


def face_figure(revs: dict[str, Revolutions], roles: dict[str, RevolutionRoles],
                rstats: dict[str, RevolutionStats], passes: Sequence[Pass],
                events: Sequence[ReportEvent], frame: FaceFrame | None = None) -> bytes:
    """Torque, vertical force and specific energy along the face, events marked.

    x: metres from the maingate, shield numbers on top (odometry when the origin is
    unknown).
    """
    plt = _plt()
    frame = frame or FaceFrame(0.0, "none", 1.75, 1)
    o = frame.origin_m
    with plt.rc_context(_RC):
        fig, axes_all = plt.subplots(4, 1, figsize=(10, 9.5), sharex=True,
                                     gridspec_kw={"height_ratios": [0.7, 2, 2, 2]})
        lane_ax, axes = axes_all[0], axes_all[1:]
        styles = ["-", "--", ":", "-."]
        for d, r in revs.items():
            ro = roles[d]
            for p in passes:
                m = np.flatnonzero(ro.cutting & (ro.pass_index == p.index))
                if m.size < 3:
                    continue
                ls = styles[p.index % len(styles)]
                lab = f"{d} drum, pass {p.index + 1} ({'lead' if p.leading == d else 'trail'})"
                x = r.face_m[m] + o
                axes[0].plot(x, _smooth(np.abs(r.mean["T_c"][m]) / 1e3, 5), ls,
                             color=DRUM_COLOURS[d], lw=1.0, label=lab)
                axes[1].plot(x, _smooth(r.mean["F_y"][m] / 1e3, 5), ls, color=DRUM_COLOURS[d],
                             lw=1.0)
                axes[2].plot(x, _smooth(rstats[d].specific_energy_j_m3[m] / 1e6, 5), ls,
                             color=DRUM_COLOURS[d], lw=1.0)
        for e in events:
            for ax in axes:
                if e.kind == "out_of_seam":
                    f1 = e.face_end_m if e.face_end_m is not None else e.face_start_m
                    ax.axvspan(min(e.face_start_m, f1) + o, max(e.face_start_m, f1) + o,
                               alpha=0.18, color=CONTACT_COLOURS[str(e.extra["contact"])],
                               lw=0)
                else:
                    ax.axvline(e.face_start_m + o, color=PICK_COLOUR, lw=1.0, ls="-")
        _event_lanes(lane_ax, events, "face", o)
        _shield_axis(lane_ax, frame)
        lane_ax.set_title("Loads along the face (5-revolution means) with the events", pad=8)
        axes[0].set_ylabel("|T_c| mean per rev. [kN m]")
        axes[1].set_ylabel("F_y mean per rev. [kN]")
        axes[2].set_ylabel("specific energy [MJ/m^3]")
        axes[2].set_xlabel(frame.axis_label())
        handles, labels = axes[0].get_legend_handles_labels()
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch

        handles += [Patch(color=CONTACT_COLOURS["roof"], alpha=0.3, label="roof contact"),
                    Patch(color=CONTACT_COLOURS["floor"], alpha=0.3, label="floor contact"),
                    Line2D([], [], color=PICK_COLOUR, lw=1.2, label="pick failure")]
        labels = [h.get_label() for h in handles]
        rows = math.ceil(len(labels) / 4)
        fig.tight_layout(rect=(0, 0.035 * rows, 1, 1))
        fig.legend(handles, labels, loc="lower center", ncol=4, framealpha=0.9,
                   bbox_to_anchor=(0.5, 0.0))
        return _png(fig)


def timeline_figure(t_ns: NDArray[np.int64], face_m: NDArray[np.float64],
                    passes: Sequence[Pass], events: Sequence[ReportEvent],
                    windows: Sequence[TimeWindow] = (), frame: FaceFrame | None = None,
                    tz: Any = None) -> bytes:
    """The shift: face position against time, passes and the events of each drum.

    ``windows``: stretches the estimate flagged (sensor dropouts: prediction only;
    divergence), hatched on both panels. Time is dated, in ``tz`` (UTC without it);
    position in metres from the maingate with the shields on the right.
    """
    import datetime as _dt

    plt = _plt()
    frame = frame or FaceFrame(0.0, "none", 1.75, 1)
    tz = tz or _dt.UTC
    o = frame.origin_m
    step = max(1, t_ns.shape[0] // 4000)
    with plt.rc_context(_RC):
        fig, (ax0, ax1) = plt.subplots(2, 1, figsize=(10, 5.8), sharex=True,
                                       gridspec_kw={"height_ratios": [2, 1.2]})
        ts = _dates(t_ns[::step])
        ax0.plot(ts, face_m[::step] + o, color="0.2", lw=1.0, label="face position")
        for p in passes:
            a, b = float(_dates(p.start_ns)), float(_dates(p.end_ns))
            ax0.axvspan(a, b, color=DRUM_COLOURS[p.leading], alpha=0.06, lw=0)
            ax0.text(0.5 * (a + b), float(np.nanmax(face_m)) + o,
                     f"pass {p.index + 1}\n{p.leading} leads", ha="center", va="top",
                     fontsize=8, color="0.3")
        ax0.set_ylabel(frame.axis_label().replace("machine position ", "machine\n"))
        _shield_axis(ax0, frame, "y")
        ax1.set_xlim(ax0.get_xlim())
        _event_lanes(ax1, events, "time")
        flagged = {w.what for w in windows}
        for w in windows:
            a, b = float(_dates(w.start_ns)), float(_dates(w.end_ns))
            for ax in (ax0, ax1):
                ax.axvspan(a, b, facecolor="none", edgecolor=WINDOW_COLOURS[w.what],
                           hatch="////", lw=0.8, zorder=0.5)
        _time_axis(ax1, tz)
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch

        ax1.legend(handles=[Patch(color=CONTACT_COLOURS["roof"], label="roof contact"),
                            Patch(color=CONTACT_COLOURS["floor"], label="floor contact"),
                            Line2D([], [], marker="v", color=PICK_COLOUR, ls="none",
                                   label="pick failure (onset)")]
                   + [Patch(facecolor="none", edgecolor=WINDOW_COLOURS[k], hatch="////",
                            label=WINDOW_LABELS[k]) for k in WINDOW_COLOURS if k in flagged],
                   loc="upper center", bbox_to_anchor=(0.5, -0.35), ncol=3 + len(flagged),
                   framealpha=0.9)
        ax0.set_title("Shift timeline: where the machine was and what the report found")
        fig.tight_layout()
        return _png(fig)


def spectrum_figure(revs: Revolutions, roles: RevolutionRoles, event: ReportEvent,
                    *, n_revs: int = 60, n_orders: int = 6) -> bytes:
    """Drum-order amplitudes (synchronous averages) before and after a lost pick."""
    plt = _plt()
    before, after, _, _ = _windows(revs, roles, event, n_revs)
    orders = np.arange(1, n_orders + 1)
    with plt.rc_context(_RC):
        fig, axes = plt.subplots(1, 3, figsize=(11, 3.8), sharey=True)
        for ax, q in zip(axes, ("T_c", "F_x", "F_y"), strict=True):
            for sel, off, colour, label in ((before, -0.2, "0.35", "before"),
                                            (after, 0.2, PICK_COLOUR, "after")):
                if sel.size == 0:
                    continue
                c = revs.coef[q][sel].mean(axis=0)
                ref = float(np.mean(np.abs(revs.mean["T_c"][sel])))
                scale = 100.0 / ref * (0.9 if q != "T_c" else 1.0)
                ax.bar(orders + off, np.abs(c[1:n_orders + 1]) * scale, width=0.4,
                       color=colour, label=f"{label} ({sel.size} rev.)")
            ax.set_xticks(orders)
            ax.set_xlabel("drum order (multiple of drum speed)")
            name = FORCES_OF[revs.drum][q]
            ax.set_title(name)
        axes[0].set_ylabel("amplitude [% of mean |T_c| / R]")
        axes[0].legend(loc="upper right")
        fig.suptitle(f"{revs.drum.capitalize()} drum: drum-order spectrum before and after "
                     f"the lost pick (pick {event.extra['pick_index']}); "
                     "odd orders = broken lacing symmetry", y=1.02)
        fig.tight_layout()
        return _png(fig)


def evidence_figure(revs: dict[str, Revolutions], det: Detections, on_score: float,
                    tz: Any = None) -> bytes:
    """Imbalance and out-of-seam score of each drum against dated time, events marked."""
    import datetime as _dt

    plt = _plt()
    tz = tz or _dt.UTC
    with plt.rc_context(_RC):
        fig, axes = plt.subplots(2, 1, figsize=(10, 6.2), sharex=True)
        for d, r in revs.items():
            t = _dates(r.t_mid_ns)
            z = det.imbalance[d]
            m = det.pick_usable[d] & np.isfinite(z)
            axes[0].plot(t[m], _smooth(np.abs(z[m]) * 100.0, 9), ".", ms=1.5,
                         color=DRUM_COLOURS[d], label=f"{d} drum")
            s = det.seam_score[d]
            ms = np.flatnonzero(np.isfinite(s))
            ts, ss = t[ms], s[ms].copy()
            # no line across a stop
            br = np.flatnonzero(np.diff(r.t_mid_ns[ms]) * 1e-9 > 10.0) + 1
            ts = np.insert(ts, br, np.nan)
            ss = np.insert(ss, br, np.nan)
            axes[1].plot(ts, ss, lw=0.7, color=DRUM_COLOURS[d], label=f"{d} drum")
        for e in det.events:
            a = float(_dates(e.start_time_ns))
            if e.kind == "pick_failure":
                axes[0].axvline(a, color=PICK_COLOUR, lw=1.0)
            else:
                end = e.end_time_ns if e.end_time_ns is not None else e.start_time_ns
                axes[1].axvspan(a, float(_dates(end)), alpha=0.2,
                                color=CONTACT_COLOURS[str(e.extra["contact"])], lw=0)
        if not any(ln.get_xydata().size for ln in axes[0].get_lines()):
            axes[0].set_ylim(0.0, 8.0)
            axes[0].text(0.5, 0.4, "no steady full-web revolution to measure the imbalance "
                         "on (the drums did not cut the full web steadily)", ha="center",
                         va="center", transform=axes[0].transAxes, fontsize=10)
        axes[0].set_ylabel("imbalance |z| (9-rev. mean)\n[% of the web]")
        axes[0].axhline(100.0 / 16.0, color="0.5", ls=":", lw=1.0)
        axes[0].text(0.0, 100.0 / 16.0, " one vane pick", va="bottom", fontsize=8, color="0.4",
                     transform=axes[0].get_yaxis_transform())
        from matplotlib.lines import Line2D

        h0, _ = axes[0].get_legend_handles_labels()
        axes[0].legend(handles=[*h0, Line2D([], [], color=PICK_COLOUR, lw=1.0,
                                            label="pick failure (onset)")],
                       loc="upper left", markerscale=6)
        axes[0].set_title("Detector evidence: pick imbalance (top) and out-of-seam score "
                          "(bottom)")
        axes[1].axhline(on_score, color="k", ls="--", lw=1.0)
        axes[1].text(0.0, on_score, " threshold", va="bottom", fontsize=8,
                     transform=axes[1].get_yaxis_transform())
        axes[1].set_ylabel("out-of-seam score\n[baseline scale units]")
        axes[1].set_yscale("symlog", linthresh=10.0)
        from matplotlib.ticker import FixedLocator, FuncFormatter, NullLocator

        # plain numbers at 1-2-5 steps (the default symlog ticks print 7.35 x 10^0)
        steps = [k * 10.0**e for e in range(5) for k in (1.0, 2.0, 5.0)]
        axes[1].yaxis.set_major_locator(FixedLocator([-5.0, -2.0, -1.0, 0.0, *steps]))
        axes[1].yaxis.set_minor_locator(NullLocator())
        axes[1].yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
        _time_axis(axes[1], tz)
        fig.tight_layout()
        return _png(fig)
