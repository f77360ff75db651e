"""SIGINT, SIGTERM and SIGHUP while a command writes: its temporary files are removed and
it exits 128 + the signal's number with one line on stderr (issue 22)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
#: Longest wait for the simulator to open its temporary file [s] (a guard against a hang,
#: not a measurement: numba's cached kernels load in a few seconds).
START_TIMEOUT_S = 120.0


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGHUP, 129),
                                           (signal.SIGINT, 130)])
def test_signal_mid_write_removes_the_temporary_file(tmp_path: Path, sig: signal.Signals,
                                                     code: int) -> None:
    out = tmp_path / "shift.mcap"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    # 8 hours of shift: it is still writing when the signal comes
    proc = subprocess.Popen([sys.executable, "-m", "shearer_cli.main", "simulate",
                             "--duration", "8h", "-o", str(out), "--quiet"],
                            cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while not any(p.name.endswith(".partial") for p in tmp_path.iterdir()):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no temporary file appeared"
            time.sleep(0.05)
        # wait for it to grow: the signal comes while blocks are written, not at the open
        tmp = next(p for p in tmp_path.iterdir() if p.name.endswith(".partial"))
        while tmp.exists() and tmp.stat().st_size < 1 << 20:
            assert time.monotonic() < deadline, "the temporary file did not grow"
            time.sleep(0.05)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=START_TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == code, err
    assert list(tmp_path.iterdir()) == []
    lines = err.strip().splitlines()
    assert lines == [f"shearer: error: stopped by {sig.name}; unfinished outputs removed"]


def test_signals_during_commit_are_held_until_the_pair_is_in_place(tmp_path: Path) -> None:
    """A signal that arrives while a pair is renamed is delivered after both renames."""
    from formats.atomic import AtomicOutput, commit_together

    seen: list[tuple[int, bool]] = []
    a, b = tmp_path / "x.parquet", tmp_path / "x.mcap"
    outs = [AtomicOutput(a, overwrite=True), AtomicOutput(b, overwrite=True)]
    previous = signal.signal(signal.SIGHUP, lambda s, _f: seen.append((s, b.exists())))
    try:
        original = outs[0]._move

        def move_then_signal() -> None:
            original()
            signal.raise_signal(signal.SIGHUP)   # between the two renames

        outs[0]._move = move_then_signal  # type: ignore[method-assign]
        commit_together(outs)
    finally:
        signal.signal(signal.SIGHUP, previous)
    assert seen == [(signal.SIGHUP, True)]


def _wait_for(cond: object, proc: subprocess.Popen[str], what: str) -> None:
    deadline = time.monotonic() + START_TIMEOUT_S
    while not cond():  # type: ignore[operator]
        assert proc.poll() is None, (what, proc.communicate())
        assert time.monotonic() < deadline, f"{what} did not happen"
        time.sleep(0.02)


def test_signal_during_the_smoother_removes_its_scratch_directory(tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    log = tmp_path / "run.mcap"
    subprocess.run([sys.executable, "-m", "shearer_cli.main", "simulate", "--scenario",
                    "plain-coal", "--duration", "300", "-o", str(log), "--quiet"],
                   cwd=tmp_path, env=env, check=True)
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    proc = subprocess.Popen([sys.executable, "-m", "shearer_cli.main", "estimate", str(log),
                             "-o", str(tmp_path / "est"), "--quiet"],
                            cwd=tmp_path, env={**env, "TMPDIR": str(scratch)},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # the smoother's checkpoints: the forward pass has written some of them
        _wait_for(lambda: any(scratch.glob("shearer-smoother-*/*")), proc, "a checkpoint")
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=START_TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 143, err
    assert list(scratch.iterdir()) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.mcap", "tmp"]
