"""The `shearer report` acceptance criteria, measured on the evaluation seeds.

Runs exactly the evaluation set of ``tests/report/test_acceptance.py`` (the seeds the
detectors were not tuned on; docs/report.md, "How well it works"): ``demo`` seeds 21-23,
the full ``plain-coal`` log of seeds 21-22, and 2-hour ``shift`` slices of seeds 12-16
with twelve lost picks per drum and shift. Each log is simulated, estimated with
``--design harmonic7-odd`` and reported with the log (for the scoring), one at a time,
and the per-log and total tables are printed and written as JSON.

Usage (from the repository root, virtualenv active)::

    nice -n 5 python benchmarks/report_acceptance.py [--work-dir /tmp/shearer-acceptance]
        [--only shift12,demo21] [--resume] [--report-only | --reestimate] [--timing]
        [--demo-seeds 1,2,3 --plain-seeds 1,2,3 --shift-seeds 1,2,3,11]
        [--machine N] [--ideal]

``--resume`` reuses the per-log scores already in the work directory (each log's score is
saved there as soon as it is done: ``NAME.score.json``); the logs, estimates and reports
stay there too, for looking into a miss; ``--report-only`` reports again from them (after
a change of the report alone: seconds instead of half an hour); ``--reestimate``
estimates the kept logs again (after a change of the estimator). ``--timing`` also times
the report of an 8-hour estimate, made as the slow test makes it (a 2-hour ``shift``
estimate of seed 21 with the default parameters, repeated four times along the shift),
with the figures and without.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

#: The evaluation set, as tests/report/test_acceptance.py runs it.
DEMO_SEEDS = (21, 22, 23)
PLAIN_SEEDS = (21, 22)
SHIFT_SEEDS = (12, 13, 14, 15, 16)
SHIFT_SLICE_S = 7200.0
SHIFT_LOST_PICK_RATE = 12.0
TIMING_SEED = 21

#: The issue's criteria.
MIN_RECALL = 0.95
MIN_PRECISION = 0.95
MAX_MEDIAN_LATENCY_REVS = 20.0
MAX_FACE_ERROR_M = 2.0
MAX_REPORT_S = 60.0


@dataclass(frozen=True, slots=True)
class Case:
    scenario: str
    seed: int
    duration_s: float | None
    many_picks: bool

    @property
    def name(self) -> str:
        return f"{self.scenario}{self.seed}"


def cases(demo: tuple[int, ...] = DEMO_SEEDS, plain: tuple[int, ...] = PLAIN_SEEDS,
          shift: tuple[int, ...] = SHIFT_SEEDS) -> list[Case]:
    out = [Case("demo", s, None, False) for s in demo]
    out += [Case("plain-coal", s, None, False) for s in plain]
    out += [Case("shift", s, SHIFT_SLICE_S, True) for s in shift]
    return out


def _seeds(text: str | None, default: tuple[int, ...]) -> tuple[int, ...]:
    if text is None:
        return default
    return tuple(int(s) for s in text.split(",") if s.strip())


def _many_picks_params(work: Path) -> Any:
    from model.params import default_params_path, load_params

    text = default_params_path().read_text()
    many = re.sub(r"^lost_pick_rate\s*=\s*[0-9.]+",
                  f"lost_pick_rate = {SHIFT_LOST_PICK_RATE}", text, flags=re.MULTILINE)
    if many == text:
        raise SystemExit("lost_pick_rate not found in the default parameters")
    path = work / "picks12.toml"
    path.write_text(many)
    return load_params(path)


def run_case(case: Case, work: Path, *, report_only: bool = False,
             reestimate: bool = False, machine: int | None = None,
             ideal: bool = False) -> dict[str, Any]:
    """Simulate, estimate, report one log; return its summary (with the score).

    ``report_only``: the log and the estimate of an earlier run are reused;
    ``reestimate``: the log is reused and estimated again; ``machine``: the simulated
    machine (None for the simulator's default); ``ideal``: the matched world.
    """
    from estimator.pipeline import EstimateOptions, estimate_log
    from model.params import load_params
    from report import ReportOptions, make_report
    from sim import simulate

    params = _many_picks_params(work) if case.many_picks else load_params()
    log = work / f"{case.name}.mcap"
    parquet = work / f"{case.name}.estimate.parquet"
    times: dict[str, float] = {}
    if not report_only:
        if not reestimate:
            t = time.perf_counter()
            world: dict[str, Any] = {"ideal": ideal}
            if machine is not None:
                world["machine"] = machine
            simulate(case.scenario, case.duration_s, case.seed, params, log, overwrite=True,
                     **world)
            times["simulate_s"] = time.perf_counter() - t
        t = time.perf_counter()
        est = estimate_log(log, work / f"{case.name}.estimate", params,
                           EstimateOptions(design="harmonic7-odd"), overwrite=True)
        times["estimate_s"] = time.perf_counter() - t
        parquet = est.parquet
    t = time.perf_counter()
    res = make_report(parquet, ReportOptions(out_dir=work / f"{case.name}.report",
                                             log=log, figures=False, overwrite=True))
    times["report_s"] = time.perf_counter() - t
    doc = res.document
    return {"name": case.name, "scenario": case.scenario, "seed": case.seed,
            "duration_s": doc["input"]["duration_s"],
            "times": {k: round(v, 1) for k, v in times.items()},
            "events": doc["events"], "score": doc["score"], "warnings": doc.get("warnings")}


def _length(e: dict[str, Any]) -> float:
    f0, f1 = e.get("face_start_m"), e.get("face_end_m")
    return math.inf if f0 is None or f1 is None else abs(float(f1) - float(f0))


def summarise(r: dict[str, Any]) -> dict[str, Any]:
    """The numbers of the criteria for one log (or, pooled, for several)."""
    sp, ss = r["score"]["pick_failure"], r["score"]["out_of_seam"]
    elig_matches = [m for m in ss["matches"] if m["eligible"]]
    missed = ss["missed"]
    missed_elig = [m for m in missed if _length(m) >= 2.0 and m.get("depth_m", 0.0) >= 0.1]
    return {
        "name": r["name"],
        "events": len(r["events"]),
        "picks_true": sp["true"], "picks_detected": sp["detected"],
        "picks_matched": sp["matched"],
        "latencies_revs": [m["latency_revolutions"] for m in sp["matches"]],
        "seam_true": ss["true"], "seam_detected": ss["detected"], "seam_found": ss["found"],
        "seam_eligible": ss["acceptance_subset"]["true"],
        "seam_eligible_found": ss["acceptance_subset"]["found"],
        "seam_false": len(ss["false"]),
        "start_err_elig": [m["face_start_error_m"] for m in elig_matches],
        "end_err_elig": [m["face_end_error_m"] for m in elig_matches
                         if m["face_end_error_m"] is not None],
        "start_err_all": [m["face_start_error_m"] for m in ss["matches"]],
        "end_err_all": [m["face_end_error_m"] for m in ss["matches"]
                        if m["face_end_error_m"] is not None],
        "found_depths": [m["depth_m"] for m in ss["matches"] if m["depth_m"] is not None],
        "missed": missed, "missed_eligible": missed_elig,
        "picks_missed": sp["missed"], "picks_false": sp["false"], "seam_false_list": ss["false"],
        "picks_not_scored": sp.get("not_scored", []),
        "latency_median_of_log": sp["latency_revolutions"]["median"],
        "times": r.get("times", {}),
    }


def _ratio(a: int, b: int) -> float | None:
    return None if b == 0 else a / b


def _pct(x: float | None) -> str:
    return "  -  " if x is None else f"{100 * x:5.1f}"


def _med(x: list[float]) -> float | None:
    return float(np.median(x)) if x else None


def _mx(x: list[float]) -> float | None:
    return float(np.max(x)) if x else None


def _f(x: float | None, fmt: str = "5.2f") -> str:
    return "  -  " if x is None else format(x, fmt)


def pool(rows: list[dict[str, Any]]) -> dict[str, Any]:
    tot: dict[str, Any] = {"name": "total"}
    for k in ("events", "picks_true", "picks_detected", "picks_matched", "seam_true",
              "seam_detected", "seam_found", "seam_eligible", "seam_eligible_found",
              "seam_false"):
        tot[k] = sum(r[k] for r in rows)
    for k in ("latencies_revs", "start_err_elig", "end_err_elig", "start_err_all",
              "end_err_all", "found_depths", "missed", "missed_eligible", "picks_missed",
              "picks_false", "seam_false_list", "picks_not_scored"):
        tot[k] = [x for r in rows for x in r[k]]
    tot["latency_median_of_log"] = None
    tot["times"] = {k: sum(r["times"].get(k, 0.0) for r in rows)
                    for k in ("simulate_s", "estimate_s", "report_s")}
    return tot


HEADER = ("log          ev | picks t/d/m  rec%  prec% lat(med,max) | seam t elig fnd/el "
          "det false rec%el prec% | start err max/med | end err max/med | shallowest found, "
          "deepest missed [m]")


def line(r: dict[str, Any]) -> str:
    pr = _ratio(r["picks_matched"], r["picks_true"])
    pp = _ratio(r["picks_matched"], r["picks_detected"])
    sr = _ratio(r["seam_eligible_found"], r["seam_eligible"])
    sprec = _ratio(r["seam_detected"] - r["seam_false"], r["seam_detected"])
    lat = r["latencies_revs"]
    deepest = max((m.get("depth_m", math.nan) for m in r["missed"]), default=None)
    return (f"{r['name']:<12}{r['events']:3d} | {r['picks_true']:3d}/{r['picks_detected']:3d}/"
            f"{r['picks_matched']:3d} {_pct(pr)} {_pct(pp)} {_f(_med(lat), '5.1f')},"
            f"{_f(_mx(lat), '5.0f')} | {r['seam_true']:3d} {r['seam_eligible']:3d} "
            f"{r['seam_eligible_found']:3d}/{r['seam_eligible']:<3d} {r['seam_detected']:3d} "
            f"{r['seam_false']:3d}  {_pct(sr)} {_pct(sprec)} | "
            f"{_f(_mx(r['start_err_elig']))}/{_f(_med(r['start_err_elig']))} | "
            f"{_f(_mx(r['end_err_elig']))}/{_f(_med(r['end_err_elig']))} | "
            f"{_f(min(r['found_depths'], default=None), '6.4f')}, "
            f"{_f(deepest, '6.4f')}")


def verdict(tot: dict[str, Any], plain: list[dict[str, Any]]) -> list[tuple[str, str, bool]]:
    pr = _ratio(tot["picks_matched"], tot["picks_true"])
    pp = _ratio(tot["picks_matched"], tot["picks_detected"])
    lat = _med(tot["latencies_revs"])
    sr = _ratio(tot["seam_eligible_found"], tot["seam_eligible"])
    sprec = _ratio(tot["seam_detected"] - tot["seam_false"], tot["seam_detected"])
    errs = tot["start_err_elig"] + tot["end_err_elig"]
    plain_events = sum(r["events"] for r in plain)
    return [
        ("lost picks recall >= 95 %",
         f"{tot['picks_matched']}/{tot['picks_true']} = {_pct(pr)} %",
         pr is not None and pr >= MIN_RECALL),
        ("lost picks precision >= 95 %",
         f"{tot['picks_matched']}/{tot['picks_detected']} = {_pct(pp)} %",
         pp is not None and pp >= MIN_PRECISION),
        ("lost picks median latency <= 20 revolutions",
         f"{_f(lat, '.1f')} revolutions (all matches pooled)",
         lat is not None and lat <= MAX_MEDIAN_LATENCY_REVS),
        ("out of seam (>= 2 m, >= 0.1 m) recall >= 95 %",
         f"{tot['seam_eligible_found']}/{tot['seam_eligible']} = {_pct(sr)} %",
         sr is not None and sr >= MIN_RECALL),
        ("out of seam precision >= 95 %",
         f"{tot['seam_detected'] - tot['seam_false']}/{tot['seam_detected']} = "
         f"{_pct(sprec)} %", sprec is not None and sprec >= MIN_PRECISION),
        ("out of seam start and end within 2 m (eligible episodes)",
         f"max {_f(_mx(errs))} m (start max {_f(_mx(tot['start_err_elig']))}, end max "
         f"{_f(_mx(tot['end_err_elig']))})",
         bool(errs) and max(errs) <= MAX_FACE_ERROR_M),
        *([("no event on healthy full plain-coal", f"{plain_events} events on "
            f"{len(plain)} logs", plain_events == 0)] if plain else []),
    ]


def timing(work: Path) -> dict[str, Any]:
    """The report of an 8-hour estimate, made as the slow test makes it."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from estimator.pipeline import EstimateOptions, estimate_log
    from model.params import load_params
    from report import ReportOptions, make_report
    from sim import simulate

    params = load_params()
    log = work / f"timing-shift{TIMING_SEED}.mcap"
    simulate("shift", SHIFT_SLICE_S, TIMING_SEED, params, log, overwrite=True)
    est = estimate_log(log, work / f"timing-shift{TIMING_SEED}.estimate", params,
                       EstimateOptions(design="harmonic7-odd"), overwrite=True)
    table = pq.read_table(est.parquet)
    t = table.column("log_time_ns").to_numpy()
    span = int(t[-1] - t[0]) + 20_000_000
    col = table.schema.get_field_index("log_time_ns")
    parts = [table.set_column(col, "log_time_ns", pa.array(t + k * span)) for k in range(4)]
    eight = work / "timing-shift8h.parquet"
    pq.write_table(pa.concat_tables(parts).replace_schema_metadata(table.schema.metadata),
                   eight)
    out: dict[str, Any] = {"estimate_rows": 4 * table.num_rows,
                           "estimate_hours": 4 * span * 1e-9 / 3600.0}
    for figures in (True, False):
        started = time.perf_counter()
        make_report(eight, ReportOptions(out_dir=work / f"timing-report-fig{int(figures)}",
                                         figures=figures, overwrite=True))
        out[f"report_s_figures_{str(figures).lower()}"] = round(time.perf_counter() - started,
                                                                 1)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--work-dir", type=Path, default=Path("/tmp/shearer-acceptance"))
    ap.add_argument("--only", default="", help="comma-separated log names (demo21, shift12)")
    ap.add_argument("--resume", action="store_true",
                    help="reuse NAME.score.json already in the work directory")
    ap.add_argument("--report-only", action="store_true",
                    help="report again from the logs and estimates in the work directory")
    ap.add_argument("--reestimate", action="store_true",
                    help="estimate again from the logs in the work directory, then report")
    ap.add_argument("--timing", action="store_true", help="also time an 8-hour report")
    ap.add_argument("--no-cases", action="store_true", help="only --timing")
    ap.add_argument("--machine", type=int, default=None,
                    help="simulated machine (docs/machine.md; default: the simulator's)")
    ap.add_argument("--ideal", action="store_true",
                    help="simulate the ideal (matched) world instead of the honest one")
    for kind, default in (("demo", DEMO_SEEDS), ("plain", PLAIN_SEEDS), ("shift", SHIFT_SEEDS)):
        ap.add_argument(f"--{kind}-seeds", default=None,
                        help=f"comma-separated seeds instead of the evaluation set's "
                             f"{','.join(map(str, default))} ('' for none), e.g. the "
                             f"tuning seeds or fresh ones, in their own --work-dir")
    args = ap.parse_args(argv)
    work: Path = args.work_dir
    work.mkdir(parents=True, exist_ok=True)
    only = {s for s in args.only.split(",") if s}
    results: list[dict[str, Any]] = []
    chosen = cases(_seeds(args.demo_seeds, DEMO_SEEDS), _seeds(args.plain_seeds, PLAIN_SEEDS),
                   _seeds(args.shift_seeds, SHIFT_SEEDS))
    for case in ([] if args.no_cases else chosen):
        if only and case.name not in only:
            continue
        saved = work / f"{case.name}.score.json"
        if args.resume and saved.exists():
            r = json.loads(saved.read_text())
        else:
            print(f"[{time.strftime('%H:%M:%S')}] {case.name} ...", flush=True)
            r = run_case(case, work, report_only=args.report_only, reestimate=args.reestimate,
                         machine=args.machine, ideal=args.ideal)
            saved.write_text(json.dumps(r, indent=1))
            print(f"[{time.strftime('%H:%M:%S')}] {case.name} done {r['times']}", flush=True)
        results.append(r)
    out: dict[str, Any] = {}
    if results:
        rows = [summarise(r) for r in results]
        tot = pool(rows)
        print()
        print(HEADER)
        for row in [*rows, tot]:
            print(line(row))
        print(f"\nlatency: median of the logs' medians "
              f"{_f(_med([r['latency_median_of_log'] for r in rows if r['latency_median_of_log'] is not None]), '.1f')}"  # noqa: E501
              f" revolutions; pooled {_f(_med(tot['latencies_revs']), '.1f')}")
        print(f"face errors, all found episodes (eligible or not): start max "
              f"{_f(_mx(tot['start_err_all']))} median {_f(_med(tot['start_err_all']))}, end max "
              f"{_f(_mx(tot['end_err_all']))} median {_f(_med(tot['end_err_all']))} m")
        print(f"shallowest episode found: {_f(min(tot['found_depths'], default=None), '.4f')} m")
        for m in sorted(tot["missed"], key=lambda m: -m.get("depth_m", 0.0)):
            print(f"missed episode: depth {m.get('depth_m')} m, length {_length(m):.2f} m, "
                  f"{m['drum']} {m.get('contact')} at {m['start_time_ns']}")
        for m in tot["picks_missed"]:
            print(f"missed pick: {m}")
        for m in tot["picks_false"]:
            print(f"false pick: {m}")
        for m in tot["picks_not_scored"]:
            print(f"pick lost after its drum's last cutting revolution (not scored): {m}")
        for m in tot["seam_false_list"]:
            print(f"false out-of-seam: {m}")
        plain = [r for r in rows if r["name"].startswith("plain-coal")]
        checks = verdict(tot, plain) if not only else []
        print()
        for name, value, ok in checks:
            print(f"{'PASS' if ok else 'FAIL'}  {name}: {value}")
        out = {"rows": rows, "total": tot,
               "criteria": [{"criterion": n, "value": v, "pass": ok} for n, v, ok in checks]}
    if args.timing:
        tm = timing(work)
        print(f"\n8-hour report ({tm['estimate_hours']:.2f} h of estimate): "
              f"{tm['report_s_figures_true']} s with figures, "
              f"{tm['report_s_figures_false']} s without")
        out["timing"] = tm
    (work / "summary.json").write_text(json.dumps(out, indent=1, default=str))
    print(f"\nwritten: {work / 'summary.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
