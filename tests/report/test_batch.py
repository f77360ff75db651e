"""`shearer batch`: resumable, one bad log does not stop the others, Dask, the set's tables.

The logs are tiny (25 s of the demo and plain-coal scenarios, simulated once per
session): the batch machinery is under test, not the detectors.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from model.params import ShearerParams
from report.batch import MANIFEST, BatchOptions, log_digest, run_batch
from shearer_cli.main import app
from sim import simulate

TINY_S = 25.0
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def tiny_logs(tmp_path_factory: pytest.TempPathFactory, params: ShearerParams) -> list[Path]:
    """Four 25-s logs: the demo's start (seeds 11, 12) and plain coal (seeds 13, 14)."""
    d = tmp_path_factory.mktemp("batch-logs")
    out = []
    for name, scenario, seed in (("a", "demo", 11), ("b", "demo", 12),
                                 ("c", "plain-coal", 13), ("d", "plain-coal", 14)):
        p = d / f"{name}.mcap"
        simulate(scenario, TINY_S, seed, params, p)
        out.append(p)
    return out


def _logs_dir(tmp_path: Path, logs: list[Path]) -> Path:
    d = tmp_path / "logs"
    d.mkdir()
    for p in logs:
        shutil.copy2(p, d / p.name)
    return d


def _comparable(log_dir: Path) -> dict[str, object]:
    """A log's outputs as they must be identical between runs: every file's bytes, but
    for report.json the report's own timings."""
    out: dict[str, object] = {}
    for p in sorted(log_dir.rglob("*")):
        if p.is_file() and p.name != MANIFEST:
            out[str(p.relative_to(log_dir))] = p.read_bytes()
    doc = json.loads(out.pop("report.json"))  # type: ignore[arg-type]
    doc.pop("timing_s", None)
    out["report.json"] = doc
    return out


def _whole(log_dir: Path) -> None:
    """Every output the manifest lists is there with its recorded size and digest, and
    no temporary file is left."""
    import hashlib

    man = json.loads((log_dir / MANIFEST).read_text())
    for rel, info in man["outputs"].items():
        data = (log_dir / rel).read_bytes()
        assert len(data) == info["size"], rel
        assert hashlib.sha256(data).hexdigest() == info["sha256"], rel
    assert not list(log_dir.rglob("*.partial"))
    json.loads((log_dir / "report.json").read_text())
    pq.read_table(log_dir / "revolutions.parquet")


def test_resumes_and_skips_what_is_done(tmp_path: Path, tiny_logs: list[Path]) -> None:
    logs = _logs_dir(tmp_path, tiny_logs[:2])
    out = tmp_path / "out"
    first = run_batch([logs], BatchOptions(out_dir=out))
    assert [o.outcome for o in first.outcomes] == ["done", "done"]
    assert first.code == 0
    before = {n: _comparable(out / n) for n in ("a", "b")}
    stamps = {p: p.stat().st_mtime_ns for p in (out / "a").rglob("*") if p.is_file()}

    again = run_batch([logs], BatchOptions(out_dir=out))
    assert [o.outcome for o in again.outcomes] == ["skipped", "skipped"]
    assert [o.previous for o in again.outcomes] == ["done", "done"]
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps   # nothing rewritten

    # a run killed while on log b: its outputs may be there, its manifest is not
    (out / "b" / MANIFEST).unlink()
    (out / "b" / ".report.json.x.partial").write_bytes(b"half")
    resumed = run_batch([logs], BatchOptions(out_dir=out))
    assert {o.name: o.outcome for o in resumed.outcomes} == {"a": "skipped", "b": "done"}
    assert {n: _comparable(out / n) for n in ("a", "b")} == before
    _whole(out / "b")

    forced = run_batch([logs], BatchOptions(out_dir=out, force=True))
    assert [o.outcome for o in forced.outcomes] == ["done", "done"]


def test_changed_log_or_parameters_are_redone(tmp_path: Path, tiny_logs: list[Path]) -> None:
    logs = _logs_dir(tmp_path, tiny_logs[:2])
    out = tmp_path / "out"
    run_batch([logs], BatchOptions(out_dir=out))
    # parameters with another content: every log again
    text = (ROOT / "model" / "data" / "shearer-default.toml").read_text()
    changed = tmp_path / "machine.toml"
    changed.write_text(text.replace("lost_pick_rate = 1.0", "lost_pick_rate = 2.0"))
    assert changed.read_text() != text
    redo = run_batch([logs], BatchOptions(out_dir=out, params_path=changed))
    assert [o.outcome for o in redo.outcomes] == ["done", "done"]
    # a log replaced by another of the same size and timestamps: its content differs
    a, b = logs / "a.mcap", logs / "b.mcap"
    st = a.stat()
    digest_a = log_digest(a)
    data = bytearray(a.read_bytes())
    data[100:110] = bytes(10)
    a.write_bytes(bytes(data))
    os.utime(a, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert log_digest(a) != digest_a
    third = run_batch([logs], BatchOptions(out_dir=out, params_path=changed))
    assert {o.name: o.outcome for o in third.outcomes}["b"] == "skipped"
    assert {o.name: o.outcome for o in third.outcomes}["a"] != "skipped"
    assert b.exists()


def test_a_bad_log_does_not_stop_the_others(tmp_path: Path, tiny_logs: list[Path]) -> None:
    logs = _logs_dir(tmp_path, tiny_logs[:1])
    (logs / "junk.mcap").write_bytes(b"not a log at all" * 10)
    data = tiny_logs[1].read_bytes()
    (logs / "cut.mcap").write_bytes(data[: int(len(data) * 0.8)])   # power lost mid-write
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["batch", str(logs), "-o", str(out), "-j", "1", "-q"])
    assert res.exit_code == 4, res.output   # the worst: damaged (4) over bad input (3)
    doc = json.loads((out / "batch.json").read_text())
    by = {row["name"]: row for row in doc["logs"]}
    assert by["a"]["outcome"] == "done"
    assert by["cut"]["outcome"] == "damaged" and by["cut"]["code"] == 4
    assert by["junk"]["outcome"] == "failed" and by["junk"]["code"] == 3
    assert "not an MCAP file" in by["junk"]["error"] and "\n" not in by["junk"]["error"]
    assert doc["exit_code"] == 4 and doc["counts"]["failed"] == 1
    # the damaged log's report is finished (skipped next time, still exit 4); the bad
    # one is tried again
    res2 = CliRunner(env={"COLUMNS": "250"}).invoke(
        app, ["batch", str(logs), "-o", str(out), "-j", "1"])
    assert res2.exit_code == 4
    assert "skipped (damaged)" in res2.output, res2.output
    assert "not an MCAP file" in res2.output
    doc2 = json.loads((out / "batch.json").read_text())
    assert {r["name"]: r["outcome"] for r in doc2["logs"]} == {
        "a": "skipped", "cut": "skipped", "junk": "failed"}


def test_no_log_found_is_bad_input(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    res = CliRunner().invoke(app, ["batch", str(tmp_path / "empty"), "-o",
                                   str(tmp_path / "out"), "-j", "1"])
    assert res.exit_code == 3
    assert "no log found" in res.output


def test_fail_on_exits_1(tmp_path: Path, demo_log: Path) -> None:
    out = tmp_path / "out"
    args = ["batch", str(demo_log), "-o", str(out), "-j", "1", "-q",
            "--fail-on", "pick_failure"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 1, res.output
    assert "found pick_failure (--fail-on)" in res.output
    again = CliRunner().invoke(app, args)   # skipped: the same verdict
    assert again.exit_code == 1
    assert json.loads((out / "batch.json").read_text())["counts"]["skipped"] == 1
    plain = CliRunner().invoke(app, args[:-2])
    assert plain.exit_code == 0


def test_shift_and_event_tables(tmp_path: Path, tiny_logs: list[Path], demo_log: Path) -> None:
    out = tmp_path / "out"
    run_batch([tiny_logs[0], demo_log], BatchOptions(out_dir=out))
    shifts = pq.read_table(out / "shifts.parquet")
    assert shifts.num_rows == 2
    units = {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in shifts.schema}
    for col, unit in {"start_time": "UTC", "duration_s": "s", "metres_cut_m": "m",
                      "cutting_hours_h": "h", "specific_energy_left_mj_m3": "MJ/m^3",
                      "specific_energy_right_mj_m3": "MJ/m^3", "lost_picks_left": "picks",
                      "lost_picks_right": "picks", "out_of_seam_roof_m": "m",
                      "out_of_seam_floor_m": "m"}.items():
        assert units[col] == unit, col
    rows = {r["name"]: r for r in shifts.to_pylist()}
    demo = json.loads((out / "demo" / "report.json").read_text())
    n_picks = sum(1 for e in demo["events"] if e["kind"] == "pick_failure")
    assert rows["demo"]["lost_picks_left"] + rows["demo"]["lost_picks_right"] == n_picks
    assert rows["demo"]["duration_s"] == pytest.approx(180.0, abs=0.5)
    assert rows["a"]["damaged"] is False and rows["a"]["diverged"] is False
    events = pq.read_table(out / "events.parquet")
    assert events.num_rows == len(demo["events"])
    assert set(events.column("name").to_pylist()) == {"demo"}
    assert (events.schema.field("face_start_m").metadata or {})[b"unit"] == b"m"
    page = (out / "trend.html").read_text()
    assert "{{" not in page and "}}" not in page
    assert page.count("<tr>") == 3   # the header and one row per log
    for png in ("lost_picks.png", "out_of_seam.png", "specific_energy.png"):
        assert (out / "trend" / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"trend/{png}" in page


@pytest.mark.filterwarnings("ignore::ResourceWarning")
@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_dask_cluster_survives_a_killed_worker(tmp_path: Path, tiny_logs: list[Path]) -> None:
    """A real LocalCluster (2 worker processes on 127.0.0.1) through --scheduler; one
    worker is killed while it processes a log: the batch still completes, every output
    whole."""
    from distributed import Client, LocalCluster

    logs = _logs_dir(tmp_path, tiny_logs)
    out = tmp_path / "out"
    killed: list[int] = []
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster, Client(cluster) as client:
        stop = threading.Event()

        def kill_one_mid_task() -> None:
            while not stop.is_set():
                busy = [w for w, keys in client.processing().items() if keys]
                # a log directory without its manifest: a task is under way
                started = ([p for p in out.iterdir() if p.is_dir() and p.name != "trend"
                            and not (p / MANIFEST).exists()] if out.exists() else [])
                if busy and started:
                    pid = client.run(os.getpid, workers=[busy[0]])[busy[0]]
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)
                    return
                time.sleep(0.05)

        killer = threading.Thread(target=kill_one_mid_task, daemon=True)
        killer.start()
        res = CliRunner().invoke(app, ["batch", str(logs), "-o", str(out), "-q",
                                       "--scheduler", cluster.scheduler_address])
        stop.set()
        killer.join(5)
    assert killed, "no worker was killed mid-task"
    assert res.exit_code == 0, res.output
    doc = json.loads((out / "batch.json").read_text())
    assert [r["outcome"] for r in doc["logs"]] == ["done"] * 4
    for name in ("a", "b", "c", "d"):
        _whole(out / name)


def _kill_when(cmd: list[str], ready: Callable[[], bool], env: dict[str, str]) -> None:
    proc = subprocess.Popen([sys.executable, "-c", "from shearer_cli.main import app; app()",
                             *cmd], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 300.0
        while proc.poll() is None and not ready() and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        proc.kill()
        proc.wait()


MOMENTS = {
    # in the middle of the first log (its directory there, no manifest yet)
    "first log": lambda out: (out / "a").is_dir() and not (out / "a" / MANIFEST).exists(),
    # the first log done, the second under way
    "between logs": lambda out: (out / "a" / MANIFEST).exists(),
    # the second log's estimate written, its report not yet
    "second report": lambda out: (out / "b" / "estimate.parquet").exists(),
}


@pytest.mark.parametrize("moment", ["first log", "between logs", "second report"])
def test_killed_and_resumed_gives_the_same_outputs(tmp_path: Path, tiny_logs: list[Path],
                                                   moment: str) -> None:
    """A `shearer batch` process killed (SIGKILL) at a moment, then run again: the same
    outputs as an uninterrupted batch."""
    logs = _logs_dir(tmp_path, tiny_logs[:2])
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    # the uninterrupted batch, in the same directory (the outputs name their paths)
    run_batch([logs], BatchOptions(out_dir=out))
    ref = {name: _comparable(out / name) for name in ("a", "b")}
    shutil.rmtree(out)
    _kill_when(["batch", str(logs), "-o", str(out), "-j", "1", "-q"],
               lambda: MOMENTS[moment](out), env)
    assert not (out / "batch.json").exists(), "the batch ended before it was killed"
    resumed = run_batch([logs], BatchOptions(out_dir=out))
    assert {o.outcome for o in resumed.outcomes} <= {"done", "skipped"}
    for name in ("a", "b"):
        _whole(out / name)
        assert _comparable(out / name) == ref[name], name
