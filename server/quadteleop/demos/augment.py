"""Augmentation as in the paper (section V-C): time delays and amplitude scaling.

A delay shifts novice and expert by the same time, padding the start with the
first sample (the robot was holding that command); a scale multiplies a channel
of both takes by the same factor (a signed factor also mirrors it). The paper's
experts are time invariant and approximately scale invariant, so an augmented
pair is still a plausible demonstration.
"""

from __future__ import annotations

import numpy as np

from .formats import DT_S, Pair


def augment_pair(
    pair: Pair, delay_s: float = 0.0, scale_v: float = 1.0, scale_r: float = 1.0
) -> Pair:
    """A delayed and scaled copy of ``pair`` (same length; the tail is cut)."""
    d = int(round(delay_s / DT_S))
    if d < 0:
        raise ValueError("delay_s must be non-negative")
    if max(abs(scale_v), abs(scale_r)) > 1.0:
        raise ValueError("scales must lie in [-1, 1] to keep commands normalised")
    k = np.array([scale_v, scale_r])
    out = []
    for take in (pair.novice, pair.expert):
        a = take.as_array()
        a = np.concatenate([np.repeat(a[:1], d, axis=0), a], axis=0)[: len(pair)]
        out.append(a * k)
    return Pair.from_arrays(out[0], out[1], manoeuvre=pair.manoeuvre, source=pair.source)


def augmented_set(
    pairs: list[Pair],
    n: int,
    seed: int = 0,
    max_delay_s: float = 1.0,
    scale_range: tuple[float, float] = (0.3, 1.0),
) -> list[Pair]:
    """``n`` augmented demonstrations cycling through ``pairs`` with random delays and scales.

    Each channel's scale is drawn from ``scale_range`` with a random sign.
    """
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        p = pairs[i % len(pairs)]
        sv, sr = rng.uniform(*scale_range, size=2) * rng.choice([-1.0, 1.0], size=2)
        out.append(augment_pair(p, float(rng.uniform(0.0, max_delay_s)), float(sv), float(sr)))
    return out
