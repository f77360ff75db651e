"""Fuzz `shearer estimate` and `shearer recover` end to end on damaged shearer logs.

``benchmarks/fuzz_mcap.py`` fuzzes the readers; this drives the whole command on
mutated copies of a small synthetic shearer log (3 s, every channel), so that the
estimator's own checks (channels, fields, time bases, the grid) meet damaged data
too. A *crash* is an exception other than the command's exit, an exit code outside
the README's table (0, 2, 3, 4, 5), or a traceback in the output. The seed is written
without CRCs and uncompressed, so mutations reach the records, the times and the
values instead of failing a checksum. Random mutations (truncations, byte flips,
overwrites with extreme values, insertions, deletions); bounded in time. Run from the
repository root::

    python benchmarks/fuzz_estimate.py --seconds 300

Crashing inputs are saved as ``fuzz_estimate_crash_N.mcap`` in the current directory.
"""

from __future__ import annotations

import argparse
import random
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mutations import mutate  # benchmarks/, the script's directory
from typer.testing import CliRunner  # noqa: TID251 - this drives the CLI, as its tests do

from model.params import load_params
from shearer_cli.main import app
from tests.estimator.synthetic import generate
from tests.hardening.logs import rewrite, write

ALLOWED = {0, 2, 3, 4, 5}


def make_seed(scratch: Path) -> bytes:
    span, _ = generate(load_params(), 3.0, 7)
    log = write(scratch / "seed_crc.mcap", span, chunk_size=4096)
    return rewrite(log, scratch / "seed.mcap", crcs=False, compress=False,
                   chunk_size=4096).read_bytes()


def one_input(data: bytes, scratch: Path, runner: CliRunner) -> tuple[str | None, int]:
    """Run both commands on ``data``: (a description of the crash or None, estimate's
    exit code)."""
    log = scratch / "input.mcap"
    log.write_bytes(data)
    codes = []
    for args in (["estimate", str(log), "-o", str(scratch / "est"), "--force", "-q",
                  "--no-smoother"],
                 ["recover", str(log), "-o", str(scratch / "fixed.mcap"), "--force", "-q"]):
        r = runner.invoke(app, args)
        codes.append(r.exit_code)
        if r.exception is not None and not isinstance(r.exception, SystemExit):
            return f"{args[0]}: {r.exception!r}", codes[0]
        if r.exit_code not in ALLOWED:
            return f"{args[0]}: exit {r.exit_code}: {r.output[-300:]}", codes[0]
        if "Traceback" in r.output:
            return f"{args[0]}: traceback in the output", codes[0]
    return None, codes[0]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=120.0)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    rnd = random.Random(args.seed)
    runner = CliRunner()
    with tempfile.TemporaryDirectory(prefix="fuzz_estimate_") as tmp:
        scratch = Path(tmp)
        seed = make_seed(scratch)
        problem, _ = one_input(seed, scratch, runner)
        if problem is not None:
            print(f"the seed itself fails: {problem}")
            return 1
        deadline = time.monotonic() + args.seconds
        runs = crashes = 0
        codes: dict[int, int] = {}
        while time.monotonic() < deadline:
            data = mutate(seed, rnd)
            runs += 1
            problem, code = one_input(data, scratch, runner)
            codes[code] = codes.get(code, 0) + 1
            if problem is not None:
                crashes += 1
                out = Path(f"fuzz_estimate_crash_{crashes}.mcap")
                out.write_bytes(data)
                print(f"CRASH #{crashes} (saved to {out}): {problem}", file=sys.stderr)
    summary = ", ".join(f"exit {c}: {n}" for c, n in sorted(codes.items()))
    print(f"estimate/recover fuzzing: {runs} inputs in {args.seconds:.0f} s, {crashes} "
          f"crashes ({summary})")
    return 1 if crashes else 0


if __name__ == "__main__":
    raise SystemExit(main())
