"""Random byte-level edits of a seed file, shared by the fuzzers (no side effects on import).

``benchmarks/fuzz_mcap.py`` (the MCAP read path) and ``benchmarks/fuzz_estimate.py``
(`shearer estimate` end to end) mutate their seeds the same way.
"""

from __future__ import annotations

import random

__all__ = ["mutate"]

#: Words written over 8 bytes: all ones, all zeros, a length just past int32 and a NaN.
_WORDS = (b"\xff" * 8, b"\x00" * 8, (2**31).to_bytes(8, "little"),
          b"\x00\x00\x00\x00\x00\x00\xf8\x7f")


def mutate(seed: bytes, rnd: random.Random) -> bytes:
    """A few random edits of a seed: byte flips, cuts, insertions, overwrites, copies."""
    data = bytearray(seed)
    for _ in range(rnd.randint(1, 4)):
        op = rnd.randrange(6)
        pos = rnd.randrange(max(len(data), 1))
        if op == 0 and data:
            data[pos] ^= 1 << rnd.randrange(8)
        elif op == 1:
            del data[pos:]
        elif op == 2:
            data[pos:pos] = rnd.randbytes(rnd.randint(1, 16))
        elif op == 3 and data:
            data[pos : pos + 8] = rnd.choice([*_WORDS, rnd.randbytes(8)])
        elif op == 4:
            a = rnd.randrange(max(len(data), 1))
            data[pos:pos] = data[a : a + rnd.randint(1, 64)]
        elif op == 5 and data:
            del data[pos : pos + rnd.randint(1, 32)]
    return bytes(data)
