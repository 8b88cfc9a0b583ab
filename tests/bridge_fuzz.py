"""The fuzzer's packets, shared by the tests of both bridge ends."""

from __future__ import annotations

import random


def fuzz_packet(rng: random.Random, valid: list[bytes], i: int, max_random: int,
                max_truncated: int) -> bytes:
    """Packet ``i`` of a fuzz run, by ``i % 4``: random bytes (up to ``max_random``), a valid
    packet truncated (to under ``max_truncated`` bytes), a replay of a valid one, or a valid
    one with 1 to 3 bits flipped."""
    kind = i % 4
    if kind == 0:
        return rng.randbytes(rng.randrange(0, max_random))
    if kind == 1:
        return rng.choice(valid)[: rng.randrange(0, max_truncated)]
    if kind == 2:
        return rng.choice(valid)
    b = bytearray(rng.choice(valid))
    for _ in range(rng.randrange(1, 4)):
        bit = rng.randrange(8 * len(b))
        b[bit // 8] ^= 1 << (bit % 8)
    return bytes(b)
