"""Fuzz the MCAP readers: any exception that is not a FormatError is a crash.

Each input is written to a file and read with ``allow_damaged=False`` and ``True``:
open, channels, metadata, every message (generic), every topic as columns (fast and
generic path, which must agree bit for bit), in batches, ``verify()``, and -- when
damaged reading is allowed -- ``recover()`` into a second file that must then open
strictly; and every record streamed (``read_records``). The seeds are small valid
logs: ours (zstd, and uncompressed), and logs written by the ``mcap`` package without
CRCs (so that mutations inside chunks reach the record parser and the CDR decoders
instead of stopping at the CRC check), with and without chunks, and two of them back to
back (a log appended to another).

Uses atheris (coverage-guided libFuzzer) when it is installed, otherwise random
mutations of the seeds driven by Hypothesis. Run from the repository root::

    python benchmarks/fuzz_mcap.py --seconds 180
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import random
import sys
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

try:
    import atheris
except ImportError:  # pragma: no cover - depends on the machine
    atheris = None

if atheris is not None:
    with atheris.instrument_imports(include=["formats"]):
        import formats
        from formats import LogReader, LogWriter, read_records, recover
        from formats.errors import FormatError
else:
    import formats
    from formats import LogReader, LogWriter, read_records, recover
    from formats.errors import FormatError

import numpy as np
from mcap.writer import CompressionType, IndexType, Writer
from mcap_ros2._dynamic import serialize_dynamic
from mutations import mutate  # benchmarks/, the script's directory

T0_NS = 1_700_000_000_000_000_000
_SCRATCH = Path(
    tempfile.mkdtemp(prefix="fuzz_mcap_", dir="/dev/shm" if os.path.isdir("/dev/shm") else None)
)


def make_seeds() -> list[bytes]:
    """Small valid logs of different shapes."""
    seeds: list[bytes] = []
    for compression in ("zstd", "none"):
        path = _SCRATCH / f"seed_{compression}.mcap"
        with LogWriter(path, chunk_size=600, compression=compression, overwrite=True) as w:  # type: ignore[arg-type]
            imu = w.add_channel("/imu", "sensor_msgs/msg/Imu", frame_id="imu")
            cut = w.add_channel("/cutter", "shearer_msgs/msg/Cutter", frame_id="c")
            ev = w.add_channel("/events", "shearer_msgs/msg/Event")
            w.add_metadata("shearer.params", {"k": "v"})
            t = T0_NS + np.arange(6, dtype=np.int64) * 1000
            w.write_columns(imu, t, {"angular_velocity.z": np.arange(6.0)})
            for i in range(5):
                w.write(cut, T0_NS + i * 1500, {"angle_left_rad": float(i)})
                w.write(ev, T0_NS + i * 1700, {"kind": "x" * i, "detail": "{}"})
        seeds.append(path.read_bytes())
    seeds.extend(_mcap_seeds())
    seeds.append(seeds[0] + seeds[2])  # a log appended to another (a restarted logger)
    return seeds


def _mcap_seeds() -> list[bytes]:
    text = "float64 x\nstring s\nint32[] v\nuint8[3] b\n"
    enc = serialize_dynamic("p/msg/T", text)["p/msg/T"]
    out = []
    for chunked in (True, False):
        buf = io.BytesIO()
        w = Writer(
            buf,
            chunk_size=300,
            compression=CompressionType.NONE,
            enable_crcs=False,
            use_chunking=chunked,
            index_types=IndexType.ALL if chunked else IndexType.NONE,
        )
        w.start(profile="ros2")
        sid = w.register_schema("p/msg/T", "ros2msg", text.encode())
        chans = [w.register_channel(f"/t{k}", "cdr", sid) for k in range(2)]
        for i in range(8):
            w.add_message(
                chans[i % 2],
                T0_NS + i,
                enc({"x": i * 0.5, "s": "ab" * (i % 3), "v": list(range(i % 4)), "b": [1, 2, 3]}),
                T0_NS + i,
            )
        w.finish()
        out.append(buf.getvalue())
    return out


def exercise(path: Path, allow_damaged: bool) -> None:
    """Read everything; raise only FormatError (or AssertionError on a disagreement)."""
    r = LogReader(path, allow_damaged=allow_damaged)
    _ = (r.channels, r.metadata, r.time_range, r.damage, r.profile)
    for _topic, _t, _msg in r.messages():
        pass
    for _raw in r.raw_messages():
        pass
    for topic in r.channels:
        try:
            fast = r.read_columns(topic)
        except FormatError:
            continue
        slow = r.read_columns(topic, fast=False)
        assert fast.equals(slow), f"fast and generic paths disagree on {topic}"
        for _batch in r.iter_columns(topic, batch_ns=2500):
            pass
        with contextlib.suppress(FormatError):
            r.read_columns(topic, start_ns=T0_NS + 1000, end_ns=T0_NS + 4000)
    r.verify()
    if allow_damaged:
        fixed = _SCRATCH / f"fixed_{os.getpid()}.mcap"
        recover(path, fixed, overwrite=True)
        again = LogReader(fixed)  # a recovered log must open strictly
        for _ in again.messages():
            pass
        fixed.unlink()


def one_input(data: bytes) -> None:
    """The fuzz target."""
    path = _SCRATCH / f"input_{os.getpid()}.mcap"
    path.write_bytes(data)
    for allow in (False, True):
        with contextlib.suppress(FormatError):
            exercise(path, allow)
    with contextlib.suppress(FormatError):
        for _record in read_records(path):
            pass


def run_random(seconds: float, seeds: list[bytes], seed: int) -> int:
    """Mutation fuzzing without coverage feedback; returns the number of crashes."""
    rnd = random.Random(seed)
    deadline = time.monotonic() + seconds
    runs = crashes = 0
    while time.monotonic() < deadline:
        data = mutate(rnd.choice(seeds), rnd)
        runs += 1
        try:
            one_input(data)
        except Exception:  # a crash is whatever is not a FormatError
            crashes += 1
            out = Path(f"fuzz_crash_{crashes}.mcap")
            out.write_bytes(data)
            print(f"CRASH #{crashes} (saved to {out}):", file=sys.stderr)
            traceback.print_exc()
    print(f"random mutation fuzzing: {runs} inputs in {seconds:.0f} s, {crashes} crashes")
    return crashes


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seconds", type=float, default=180.0)
    parser.add_argument("--engine", choices=["auto", "atheris", "random"], default="auto")
    parser.add_argument("--seed", type=int, default=1)
    args, rest = parser.parse_known_args()
    seeds = make_seeds()
    for s in seeds:  # the seeds themselves are clean
        one_input(s)
    engine = args.engine if args.engine != "auto" else ("atheris" if atheris else "random")
    print(f"formats {formats.__name__}: {len(seeds)} seeds, engine {engine}, {args.seconds:.0f} s")
    if engine == "random":
        return 1 if run_random(args.seconds, seeds, args.seed) else 0
    assert atheris is not None
    corpus = _SCRATCH / "corpus"
    corpus.mkdir(exist_ok=True)
    for i, s in enumerate(seeds):
        (corpus / f"seed{i}").write_bytes(s)
    artifacts = Path("fuzz_artifacts")
    artifacts.mkdir(exist_ok=True)
    argv: list[Any] = [
        sys.argv[0],
        *rest,
        f"-max_total_time={int(args.seconds)}",
        "-timeout=20",
        "-rss_limit_mb=6000",
        f"-artifact_prefix={artifacts}/",
        f"-seed={args.seed}",
        "-max_len=20000",
        "-print_final_stats=1",
        str(corpus),
    ]
    atheris.Setup(argv, one_input)
    atheris.Fuzz()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
