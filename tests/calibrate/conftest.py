"""Simulated calibration logs and their fits, shared by the calibration tests.

Seeds (ideal world, ``simulate(..., ideal=True)``: the strain gains are drawn from the
seed, nothing else differs from the parameter file): machines of seeds from 1000 on
were never looked at while the procedure was developed (that used seeds 1-7). The two
of the default run were picked from the simulator's gain draws alone
(``sim.machine.true_strain_gains``, no fit involved): 1000 has K_eps_l 12.6 % below and
K_eps_c 9.4 % above nominal, 1014 K_eps_l 12.9 % above; the slow tests add 1001-1004 as
they come. The true gains are read from the
log's ``shearer.truth`` metadata here only, never by the code under test.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from calibrate.procedure import CalibrationResult, fit_log
from formats import Columns, LogReader, LogWriter
from formats.reader import LogReader as _Reader
from model.params import ShearerParams, load_params
from sim import simulate

#: Acceptance machines of the default run, and more for the slow run (module docstring).
SEEDS = (1000, 1014)
SLOW_SEEDS = (1001, 1002, 1003, 1004)
#: The seed whose log also gets a few bad samples (spikes) injected while it is read.
SPIKED_SEED = 1014


def truth_gains(path: Path) -> np.ndarray:
    """The machine's true K_eps_c, K_eps_l, K_eps_r (test side only)."""
    with LogReader(path) as r:
        g = json.loads(r.metadata["shearer.truth"]["strain_gains"])
    return np.array([g["K_eps_c"], g["K_eps_l"], g["K_eps_r"]])


@contextmanager
def truth_forbidden() -> Iterator[list[str]]:
    """Make every read of a ``/truth`` channel, or of the truth metadata, fail.

    Yields the list of topics read (for the tests to inspect)."""
    topics: list[str] = []
    read_columns = _Reader.read_columns
    messages = _Reader.messages
    iter_columns = _Reader.iter_columns

    def guard(topic: Any) -> None:
        names = [topic] if isinstance(topic, str) else list(topic or [])
        for t in names:
            topics.append(t)
            if t.startswith("/truth"):
                raise AssertionError(f"the calibration read the truth channel {t}")

    def rc(self: _Reader, topic: str, *a: Any, **k: Any) -> Any:
        guard(topic)
        return read_columns(self, topic, *a, **k)

    def ms(self: _Reader, topics: Any = None, *a: Any, **k: Any) -> Any:
        if topics is None:
            raise AssertionError("the calibration iterated over every topic (/truth too)")
        guard(topics)
        return messages(self, topics, *a, **k)

    def ic(self: _Reader, topic: str, *a: Any, **k: Any) -> Any:
        guard(topic)
        return iter_columns(self, topic, *a, **k)

    def md(self: _Reader) -> Any:
        raise AssertionError("the calibration read the log metadata (truth gains)")

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(_Reader, "read_columns", rc)
        mp.setattr(_Reader, "messages", ms)
        mp.setattr(_Reader, "iter_columns", ic)
        mp.setattr(_Reader, "metadata", property(md))
        yield topics


@dataclass(frozen=True)
class Spikes:
    """Bad samples injected into what the calibration reads (sample indices per field)."""

    fields: dict[tuple[str, str], tuple[np.ndarray, float]]


@contextmanager
def spiked(spikes: Spikes) -> Iterator[None]:
    """Add ``value`` to the given samples of a field whenever the log is read."""
    read_columns = _Reader.read_columns

    def rc(self: _Reader, topic: str, fields: Any = None, start_ns: Any = None,
           end_ns: Any = None, **k: Any) -> Any:
        cols = read_columns(self, topic, fields, start_ns, end_ns, **k)
        data = dict(cols.data)
        for (t, f), (times, value) in spikes.fields.items():
            if t == topic and f in data:
                hit = np.isin(np.asarray(cols.log_time_ns), times)
                data[f] = np.where(hit, data[f] + value, data[f])
        return Columns(cols.topic, cols.msgtype, cols.log_time_ns, data)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(_Reader, "read_columns", rc)
        yield


def make_spikes(path: Path) -> Spikes:
    """A few bad samples: chassis-strain and haulage-force spikes while flitting, arm
    strain spikes while cutting, 4 in each cut (times from the sensor log, seeded)."""
    rng = np.random.default_rng(5)
    with LogReader(path) as r:
        t0 = r.time_range[0]
        ts = np.asarray(r.read_columns("/strain", ["chassis_microstrain"]).log_time_ns)
        th = np.asarray(r.read_columns("/haulage", ["speed_m_s"]).log_time_ns)

    def pick(t: np.ndarray, n: int, *spans: tuple[float, float]) -> np.ndarray:
        out = []
        for a_s, b_s in spans:
            inside = t[(t >= t0 + a_s * 1e9) & (t < t0 + b_s * 1e9)]
            out.append(rng.choice(inside, n, replace=False))
        return np.sort(np.concatenate(out))

    cuts = ((230.0, 350.0), (440.0, 570.0))
    return Spikes({
        ("/strain", "chassis_microstrain"): (pick(ts, 6, (20.0, 136.0)), 400.0),
        ("/haulage", "force_right_n"): (pick(th, 4, (20.0, 136.0)), 3.0e5),
        ("/strain", "arm_left_microstrain"): (pick(ts, 4, *cuts), -300.0),
        ("/strain", "arm_right_microstrain"): (pick(ts, 4, *cuts), 300.0),
    })


def strip_truth(src: Path, dst: Path) -> Path:
    """Copy a log without its ``/truth`` channels and truth metadata."""
    with LogReader(src) as r, LogWriter(dst) as w:
        for topic, info in r.channels.items():
            if topic.startswith("/truth"):
                continue
            ch = w.add_channel(topic, info.msgtype, frame_id=info.frame_id or "")
            cols = r.read_columns(topic)
            data = {k: v for k, v in cols.data.items() if k != "header.frame_id"}
            w.write_columns(ch, np.asarray(cols.log_time_ns), data)
        for name, meta in r.metadata.items():
            if name != "shearer.truth":
                w.add_metadata(name, meta)
    return dst


@pytest.fixture(scope="session")
def cal_params() -> ShearerParams:
    return load_params()


@dataclass
class Calibrated:
    """One simulated calibration log and its fit (with truth reads forbidden)."""

    path: Path
    result: CalibrationResult
    topics: list[str]


@pytest.fixture(scope="session")
def calibrated(tmp_path_factory: pytest.TempPathFactory,
               cal_params: ShearerParams) -> Callable[[int], Calibrated]:
    """``calibrated(seed)``: simulate the calibration scenario for ``seed`` and fit it
    with ``fit_log`` while any read of /truth fails (the spiked seed with its bad
    samples); each seed once per session."""
    d = tmp_path_factory.mktemp("calibration_logs")
    cache: dict[int, Calibrated] = {}

    def get(seed: int) -> Calibrated:
        if seed not in cache:
            # the matched world: the procedure's figures are for gains off nominal with
            # everything else as the parameter file says (docs/calibration.md)
            path = simulate("calibration", None, seed, cal_params, d / f"cal{seed}.mcap",
                            ideal=True).path
            spikes = make_spikes(path) if seed == SPIKED_SEED else Spikes({})
            with spiked(spikes), truth_forbidden() as topics:
                cache[seed] = Calibrated(path, fit_log(path, cal_params), topics)
        return cache[seed]

    return get


@pytest.fixture(scope="session")
def short_logs(tmp_path_factory: pytest.TempPathFactory,
               cal_params: ShearerParams) -> dict[str, Path]:
    """Logs that lack manoeuvres (short and quick to simulate)."""
    d = tmp_path_factory.mktemp("short")
    return {
        "plain-coal": simulate("plain-coal", 30.0, 3, cal_params, d / "pc.mcap").path,
        # flitting and the first held level only
        "one-level": simulate("calibration", 35.0, 3, cal_params, d / "c35.mcap").path,
        # all the flitting steps, no cut
        "flitting": simulate("calibration", 110.0, 3, cal_params, d / "c110.mcap").path,
    }
