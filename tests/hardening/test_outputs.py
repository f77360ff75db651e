"""Outputs: refused when they exist (without --force) or cannot be written, never the
input, never half-written under the final name (disk full); the input never touched."""

from __future__ import annotations

import errno
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

import formats.atomic

from .conftest import Invoke, error_line, estimate


class _FullDisk:
    """A file that takes ``room`` bytes, then fails as a full disk does."""

    def __init__(self, inner: Any, room: int) -> None:
        self._inner, self._room = inner, room

    def write(self, data: Any) -> int:
        n = len(memoryview(data).cast("B"))
        if n > self._room:
            raise OSError(errno.ENOSPC, "No space left on device")
        self._room -= n
        return int(self._inner.write(data))

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)


@pytest.fixture
def full_disk(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """Every atomic output (MCAP, Parquet) runs out of space after 50 kB."""
    original = formats.atomic.AtomicOutput.__init__

    def init(self: formats.atomic.AtomicOutput, *args: Any, **kwargs: Any) -> None:
        original(self, *args, **kwargs)
        self.file = _FullDisk(self.file, 50_000)  # type: ignore[assignment]

    monkeypatch.setattr(formats.atomic.AtomicOutput, "__init__", init)
    yield


def _listing(d: Path) -> set[str]:
    return set(os.listdir(d))


def _snapshot(path: Path) -> tuple[bytes, int]:
    return path.read_bytes(), path.stat().st_mtime_ns


def test_existing_output_is_refused_then_replaced_with_force(shearer: Invoke,
                                                             healthy_log: Path,
                                                             tmp_path: Path) -> None:
    (tmp_path / "est.mcap").write_bytes(b"yesterday's estimate")
    before = _snapshot(healthy_log)
    r = estimate(shearer, healthy_log, tmp_path / "est", code=2)
    assert "est.mcap: already exists (use --force to replace it)" in error_line(r)
    assert (tmp_path / "est.mcap").read_bytes() == b"yesterday's estimate"
    assert not (tmp_path / "est.parquet").exists()
    estimate(shearer, healthy_log, tmp_path / "est", "--force", code=0)
    assert (tmp_path / "est.mcap").read_bytes() != b"yesterday's estimate"
    assert _snapshot(healthy_log) == before


def test_output_over_the_input_is_refused(shearer: Invoke, healthy_log: Path,
                                          tmp_path: Path) -> None:
    log = tmp_path / "shift.mcap"
    log.write_bytes(healthy_log.read_bytes())
    before = _snapshot(log)
    r = estimate(shearer, log, tmp_path / "shift", "--force", code=2)
    assert "shift.mcap: is the input log" in error_line(r)
    assert _snapshot(log) == before and _listing(tmp_path) == {"shift.mcap"}


def test_unwritable_output(shearer: Invoke, healthy_log: Path, tmp_path: Path) -> None:
    blocker = tmp_path / "reports"
    blocker.write_text("a file where a directory was meant")
    r = estimate(shearer, healthy_log, blocker / "est", code=2)
    assert str(blocker) in error_line(r)
    assert _listing(tmp_path) == {"reports"}


def test_disk_full_leaves_no_output(shearer: Invoke, healthy_log: Path, tmp_path: Path,
                                    full_disk: None) -> None:
    before = _snapshot(healthy_log)
    r = estimate(shearer, healthy_log, tmp_path / "est", code=2)
    assert "No space left on device" in error_line(r)
    assert _listing(tmp_path) == set()                # no output, no temporary file
    assert _snapshot(healthy_log) == before


def test_disk_full_while_recovering(shearer: Invoke, healthy_log: Path, tmp_path: Path,
                                    full_disk: None) -> None:
    r = shearer("recover", healthy_log, "-o", tmp_path / "copy.mcap", code=2)
    assert "No space left on device" in error_line(r)
    assert _listing(tmp_path) == set()


def test_simulate_outputs(shearer: Invoke, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                          ) -> None:
    out = tmp_path / "sim.mcap"
    out.write_bytes(b"keep me")
    r = shearer("simulate", "--duration", "2", "-o", out, "--quiet", code=2)
    assert "exists" in error_line(r) and "--force" in error_line(r)
    assert out.read_bytes() == b"keep me"
    blocker = tmp_path / "reports"
    blocker.write_text("a file")
    r = shearer("simulate", "--duration", "2", "-o", blocker / "sim.mcap", "--quiet", code=2)
    assert str(blocker) in error_line(r)
    original = formats.atomic.AtomicOutput.__init__

    def init(self: formats.atomic.AtomicOutput, *args: Any, **kwargs: Any) -> None:
        original(self, *args, **kwargs)
        self.file = _FullDisk(self.file, 100_000)  # type: ignore[assignment]

    monkeypatch.setattr(formats.atomic.AtomicOutput, "__init__", init)
    r = shearer("simulate", "--duration", "2", "-o", tmp_path / "new.mcap", "--quiet", code=2)
    assert "No space left on device" in error_line(r)
    assert _listing(tmp_path) == {"sim.mcap", "reports"}


def test_calibrate_outputs(shearer: Invoke, healthy_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "cal.toml"
    out.write_text("# the calibration of last week\n")
    r = shearer("calibrate", healthy_log, "-o", out, "-q", code=2)
    assert "already exists" in error_line(r) and "--force" in error_line(r)
    assert out.read_text() == "# the calibration of last week\n"
    r = shearer("calibrate", tmp_path / "none.mcap", "-o", tmp_path / "x.toml", "-q", code=3)
    assert "no such file" in error_line(r)
    bad = tmp_path / "machine.toml"
    bad.write_text("[chassis\nM_c = 1.0\n")
    r = shearer("calibrate", healthy_log, "-o", tmp_path / "x.toml", "--params", bad, "-q",
                code=3)
    assert "machine.toml: not valid TOML" in error_line(r) and "line 1" in error_line(r)
    assert not (tmp_path / "x.toml").exists()


def test_calibrate_refuses_an_unwritable_output_before_the_fit(
        shearer: Invoke, healthy_log: Path, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    import calibrate.procedure

    def no_fit(*_: object, **__: object) -> None:
        raise AssertionError("the fit ran before the output was checked")

    monkeypatch.setattr(calibrate.procedure, "fit_log", no_fit)
    r = shearer("calibrate", healthy_log, "-o", tmp_path / "missing" / "cal.toml", "-q",
                code=2)
    assert "does not exist" in error_line(r)
    (tmp_path / "ro").mkdir()
    (tmp_path / "ro").chmod(0o500)
    try:
        if os.access(tmp_path / "ro", os.W_OK):
            return                                   # root ignores the mode
        r = shearer("calibrate", healthy_log, "-o", tmp_path / "ro" / "cal.toml", "-q", code=2)
        assert "cannot create a file" in error_line(r)
        assert list((tmp_path / "ro").iterdir()) == []
    finally:
        (tmp_path / "ro").chmod(0o700)


def test_report_inputs_and_outputs(shearer: Invoke, healthy_estimate: Path,
                                   tmp_path: Path) -> None:
    parquet = Path(f"{healthy_estimate}.parquet")
    out = tmp_path / "rep"
    shearer("report", parquet, "--out-dir", out, "-q", code=0)
    r = shearer("report", parquet, "--out-dir", out, "-q", code=2)
    assert "already exists" in error_line(r) and "--force" in error_line(r)
    assert "no such file" in error_line(
        shearer("report", tmp_path / "none.parquet", "-q", code=3))
    junk = tmp_path / "junk.parquet"
    junk.write_text("not a table")
    assert "not a Parquet file" in error_line(shearer("report", junk, "-q", code=3))
    bad = tmp_path / "machine.toml"
    bad.write_text("[chassis\n")
    r = shearer("report", parquet, "--out-dir", tmp_path / "rep2", "--params", bad, "-q",
                code=3)
    assert "machine.toml: not valid TOML" in error_line(r)
