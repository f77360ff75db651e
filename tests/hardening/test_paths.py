"""Outputs against inputs, pairs of outputs, the umask, odd file names and inputs that are
not files (issue 22): refused before any work, with the exit codes of the README."""

from __future__ import annotations

import errno
import os
import stat
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

import formats.atomic
from formats.atomic import AtomicOutput, commit_together

from .conftest import Invoke, error_line, estimate
from .test_outputs import _FullDisk

CAL = """format_version = 1
[gains]
K_eps_c = 1.0e9
K_eps_l = 8.0e8
K_eps_r = 8.0e8
[sigma]
K_eps_c = 1.0e6
K_eps_l = 1.0e6
K_eps_r = 1.0e6
"""


def _tree(d: Path) -> dict[str, bytes]:
    """Every file under ``d`` (hidden ones included) with its bytes."""
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


@pytest.fixture
def log_copy(healthy_log: Path, tmp_path: Path) -> Path:
    log = tmp_path / "run.mcap"
    log.write_bytes(healthy_log.read_bytes())
    return log


# --- an output that is an input: refused, --force or not (exit 2) ----------------------


@pytest.mark.parametrize("link", ["same path", "symlink", "hard link"])
def test_calibrate_over_its_log_is_refused(shearer: Invoke, log_copy: Path, link: str) -> None:
    out = log_copy
    if link == "symlink":
        out = log_copy.with_name("cal.toml")
        out.symlink_to(log_copy)
    elif link == "hard link":
        out = log_copy.with_name("cal.toml")
        os.link(log_copy, out)
    before = _tree(log_copy.parent)
    r = shearer("calibrate", log_copy, "-o", out, "--force", "-q", code=2)
    assert "is the input log" in error_line(r)
    assert _tree(log_copy.parent) == before


def test_an_output_over_the_parameter_or_calibration_file_is_refused(
        shearer: Invoke, log_copy: Path, tmp_path: Path) -> None:
    from model.params import default_params_path

    params = tmp_path / "machine.toml"
    params.write_text(default_params_path().read_text())
    cal = tmp_path / "cal.toml"
    cal.write_text(CAL)
    (tmp_path / "est.parquet").symlink_to(cal)
    before = _tree(tmp_path)
    r = shearer("simulate", "--duration", "1", "-o", params, "--params", params, "--force",
                "--quiet", code=2)
    assert "is the input parameter file" in error_line(r)
    r = shearer("calibrate", log_copy, "-o", params, "--params", params, "--force", "-q",
                code=2)
    assert "is the input parameter file" in error_line(r)
    r = estimate(shearer, log_copy, tmp_path / "est", "--calibration", cal, "--force", code=2)
    assert "is the input calibration file" in error_line(r)
    r = shearer("recover", log_copy, "-o", log_copy, "--force", code=2)
    assert "is the input log" in error_line(r)
    assert _tree(tmp_path) == before


@pytest.mark.parametrize("victim", ["revolutions.parquet", "report.json"])
def test_report_over_its_input_is_refused(shearer: Invoke, healthy_estimate: Path,
                                          tmp_path: Path, victim: str) -> None:
    d = tmp_path / "D"
    d.mkdir()
    given = d / victim
    given.write_bytes(Path(f"{healthy_estimate}.parquet").read_bytes())
    before = _tree(d)
    r = shearer("report", given, "--out-dir", d, "--force", "-q", code=2)
    assert f"the input is the report's output {d / victim}" in error_line(r)
    assert _tree(d) == before


def test_report_over_its_log_is_refused(shearer: Invoke, log_copy: Path, tmp_path: Path) -> None:
    d = tmp_path / "D"
    d.mkdir()
    (d / "estimate.mcap").write_bytes(log_copy.read_bytes())
    before = _tree(d)
    r = shearer("report", log_copy, "--log", d / "estimate.mcap", "--out-dir", d, "--force",
                "-q", code=2)
    assert "the log is the report's output" in error_line(r)
    assert _tree(d) == before


# --- a pair of outputs: replaced together or not at all --------------------------------


def test_estimate_pair_kept_when_the_mcap_cannot_be_finished(
        shearer: Invoke, healthy_log: Path, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    import formats.container

    (tmp_path / "x.parquet").write_bytes(b"old parquet")
    (tmp_path / "x.mcap").write_bytes(b"old mcap")

    def no_room(*_: Any, **__: Any) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(formats.container.McapSink, "finish", no_room)
    r = estimate(shearer, healthy_log, tmp_path / "x", "--force", code=2)
    assert "No space left on device" in error_line(r)
    assert _tree(tmp_path) == {"x.parquet": b"old parquet", "x.mcap": b"old mcap"}


def test_pair_rolled_back_when_the_second_rename_fails(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    a, b = tmp_path / "x.parquet", tmp_path / "x.mcap"
    a.write_bytes(b"old a")
    b.write_bytes(b"old b")
    outs = [AtomicOutput(a, overwrite=True), AtomicOutput(b, overwrite=True)]
    outs[0].file.write(b"new a")
    outs[1].file.write(b"new b")
    real = os.replace

    def fail_on_b(src: Any, dst: Any) -> None:
        if str(src).endswith(".partial") and Path(dst) == b:
            raise OSError(errno.EIO, "Input/output error", str(dst))
        real(src, dst)

    monkeypatch.setattr(os, "replace", fail_on_b)
    with pytest.raises(formats.atomic.UnwritableOutputError, match="previous outputs are kept"):
        commit_together(outs)
    assert _tree(tmp_path) == {"x.parquet": b"old a", "x.mcap": b"old b"}


def test_report_kept_whole_when_the_disk_fills(shearer: Invoke, healthy_estimate: Path,
                                               tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    parquet = Path(f"{healthy_estimate}.parquet")
    out = tmp_path / "rep"
    shearer("report", parquet, "--out-dir", out, "-q", code=0)
    before = _tree(out)
    original = AtomicOutput.__init__
    room = {"left": 2 * max(len(v) for v in before.values())}  # some files fit, not all

    def init(self: AtomicOutput, *args: Any, **kwargs: Any) -> None:
        original(self, *args, **kwargs)
        self.file = _FullDisk(self.file, room["left"])  # type: ignore[assignment]
        room["left"] = 0

    monkeypatch.setattr(AtomicOutput, "__init__", init)
    r = shearer("report", parquet, "--out-dir", out, "--force", "-q", code=2)
    assert "No space left on device" in error_line(r)
    assert _tree(out) == before


# --- the umask ---------------------------------------------------------------------------


@pytest.fixture
def umask_027() -> Iterator[None]:
    old = os.umask(0o027)
    try:
        yield
    finally:
        os.umask(old)


def test_outputs_follow_the_umask(shearer: Invoke, healthy_log: Path, tmp_path: Path,
                                  umask_027: None) -> None:
    from calibrate.calibration_file import Calibration, write_calibration

    out = tmp_path / "cal.toml"
    write_calibration(out, Calibration((1e9, 8e8, 8e8), (1e6, 1e6, 1e6)))  # was 0600
    estimate(shearer, healthy_log, tmp_path / "est", code=0)
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in tmp_path.iterdir()}
    assert modes == {"cal.toml": 0o640, "est.parquet": 0o640, "est.mcap": 0o640}


# --- output names and directories (exit 2, nothing created) -----------------------------


def test_estimate_into_a_missing_directory_is_refused_and_not_created(
        shearer: Invoke, healthy_log: Path, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    r = shearer("estimate", healthy_log, "-o", "missing-dir/x", "-q", code=2)
    assert "directory missing-dir does not exist" in error_line(r)
    r = shearer("estimate", healthy_log, "-o", "", "-q", code=2)
    assert "is not a file name" in error_line(r)
    assert list(tmp_path.iterdir()) == []


# --- inputs that are not regular files (exit 3, never opened) ---------------------------


@pytest.mark.parametrize("kind", ["fifo", "/dev/zero"])
def test_inputs_that_are_not_files_are_refused_unread(shearer: Invoke, healthy_log: Path,
                                                      tmp_path: Path, kind: str) -> None:
    if kind == "fifo":
        path = tmp_path / "machine.toml"
        os.mkfifo(path)        # opening it for reading would block: it must not be opened
    else:
        path = Path("/dev/zero")
        if not path.exists():
            pytest.skip("this system has no /dev/zero to refuse as an input")
    out = tmp_path / "e"
    for option in ("--params", "--calibration"):
        r = estimate(shearer, healthy_log, out, option, path, code=3)
        assert "expected a regular file" in error_line(r)
    r = estimate(shearer, path, out, code=3)
    assert "log is" in error_line(r) and "expected a regular file" in error_line(r)
    r = shearer("simulate", "--duration", "1", "-o", tmp_path / "s.mcap", "--params", path,
                "--quiet", code=3)
    assert "expected a regular file" in error_line(r)
    for args in (("calibrate", path, "-o", tmp_path / "c.toml", "-q"),
                 ("recover", path, "-o", tmp_path / "r.mcap"),
                 ("evaluate", path, "--designs", "step", "-q"),
                 ("report", f"{path}", "-o", tmp_path / "rep", "-q")):
        assert "expected a regular file" in error_line(shearer(*args, code=3))
    assert sorted(p.name for p in tmp_path.iterdir()) == (
        ["machine.toml"] if kind == "fifo" else [])


def test_a_huge_parameter_file_is_refused(shearer: Invoke, healthy_log: Path,
                                          tmp_path: Path) -> None:
    from model.params import MAX_SETTINGS_FILE_BYTES, default_params_path

    big = tmp_path / "machine.toml"
    big.write_text(default_params_path().read_text()
                   + "#" * MAX_SETTINGS_FILE_BYTES + "\n")
    r = estimate(shearer, healthy_log, tmp_path / "e", "--params", big, code=3)
    assert "too large for a parameter file" in error_line(r)
    cal = tmp_path / "cal.toml"
    cal.write_text(CAL + "#" * MAX_SETTINGS_FILE_BYTES + "\n")
    r = estimate(shearer, healthy_log, tmp_path / "e", "--calibration", cal, code=3)
    assert "too large for a calibration file" in error_line(r)


# --- file names of any bytes --------------------------------------------------------------


def test_file_names_that_are_not_utf8(shearer: Invoke, healthy_log: Path,
                                      tmp_path: Path) -> None:
    name = os.fsdecode(b"sh\xffift")
    log = tmp_path / f"{name}.mcap"
    log.write_bytes(healthy_log.read_bytes())
    estimate(shearer, log, tmp_path / f"{name}.est", code=0)
    r = shearer("report", tmp_path / f"{name}.est.parquet", "--log", log,
                "--out-dir", tmp_path / f"{name}.report", "-q", code=0)
    assert "Traceback" not in r.output
    import json

    doc = json.loads((tmp_path / f"{name}.report" / "report.json").read_text())
    assert doc["input"]["log"].endswith("sh\ufffdift.mcap")
    # without --log: found next to the estimate by its fingerprint, not by its name
    shearer("report", tmp_path / f"{name}.est.parquet", "--out-dir", tmp_path / "by-print",
            "-q", code=0)
    doc = json.loads((tmp_path / "by-print" / "report.json").read_text())
    assert doc["input"]["log"] is not None
    assert doc["input"]["log"].endswith("sh\ufffdift.mcap")
    shearer("recover", log, "-o", tmp_path / f"{name}.copy.mcap", "-q", code=0)
    # a calibration file records its log's name: still valid UTF-8 TOML, and used
    from calibrate.calibration_file import Calibration, read_calibration, write_calibration

    cal = tmp_path / f"{name}.toml"
    write_calibration(cal, Calibration((1e9, 8e8, 8e8), (1e6, 1e6, 1e6), {"log": str(log)}))
    assert read_calibration(cal).source["log"].endswith("sh\ufffdift.mcap")
    estimate(shearer, log, tmp_path / "with-cal", "--calibration", cal, code=0)


def test_a_failed_report_leaves_no_directory(shearer: Invoke, tmp_path: Path) -> None:
    junk = tmp_path / "junk.parquet"
    junk.write_text("not a table")
    out = tmp_path / "new" / "rep"
    shearer("report", junk, "--out-dir", out, "-q", code=3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["junk.parquet"]


# --- a report scored against another shift's log ---------------------------------------


def test_report_refuses_a_log_the_estimate_did_not_come_from(
        shearer: Invoke, healthy_estimate: Path, healthy_log: Path, span: Any,
        tmp_path: Path) -> None:
    from .logs import write

    other_span = {t: dict(c) for t, c in span.items()}
    for columns in other_span.values():   # another shift: every channel's values 1 % up
        for field, values in list(columns.items()):
            if field != "log_time_ns" and getattr(values, "dtype", None) is not None \
                    and values.dtype.kind == "f":
                columns[field] = values * 1.01
                break
    other = write(tmp_path / "other.mcap", other_span)
    parquet = Path(f"{healthy_estimate}.parquet")
    r = shearer("report", parquet, "--log", other, "--out-dir", tmp_path / "rep", "-q",
                code=3)
    assert "is not the log" in error_line(r) and "was estimated from" in error_line(r)
    assert not (tmp_path / "rep").exists()
    shearer("report", parquet, "--log", healthy_log, "--out-dir", tmp_path / "rep", "-q",
            code=0)


def test_text_a_file_name_cannot_become_is_one_line_not_a_traceback(
        shearer: Invoke, healthy_log: Path, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The safety net under the cases above: never exit 1 (what --fail-on uses)."""
    import estimator.pipeline

    def encode(*_: Any, **__: Any) -> None:
        os.fsdecode(b"\xff").encode("utf-8")

    monkeypatch.setattr(estimator.pipeline, "estimate_log", encode)
    r = estimate(shearer, healthy_log, tmp_path / "e", code=3)
    assert "surrogates not allowed" in error_line(r)
