"""Rational Bézier curves, evaluated by de Casteljau in homogeneous coordinates.

A rational Bézier curve of degree n with control points P_i and weights w_i > 0 is

    P(t) = sum_i B_i^n(t) w_i P_i / sum_i B_i^n(t) w_i,   t in [0, 1].

Lifting each point to homogeneous coordinates (w_i P_i, w_i) makes the curve an ordinary
(polynomial) Bézier curve in one more dimension, so de Casteljau's repeated linear
interpolation applies unchanged; dividing by the last coordinate projects back. No binomial
coefficients are computed.

Example::

    >>> import numpy as np
    >>> pts = np.array([[0.0, 0.0], [0.5, 1.0], [1.0, 0.0]])
    >>> rational_bezier(pts, np.ones(3), 0.5)
    array([0.5, 0.5])
"""

from __future__ import annotations

import math

import numpy as np


def _check(points: np.ndarray, weights: np.ndarray) -> None:
    if points.ndim != 2 or weights.ndim != 1 or points.shape[0] != weights.shape[0]:
        raise ValueError(
            f"need (n+1, d) control points and n+1 weights, got {points.shape} and {weights.shape}"
        )
    if not np.all(weights > 0) or not np.all(np.isfinite(weights)):
        raise ValueError(f"rational Bézier weights must be finite and > 0, got {weights}")


def rational_bezier(points: np.ndarray, weights: np.ndarray, t: float) -> np.ndarray:
    """Point of the rational Bézier curve at parameter ``t`` (de Casteljau, homogeneous)."""
    points = np.asarray(points, dtype=float)
    weights = np.asarray(weights, dtype=float)
    _check(points, weights)
    if not 0.0 <= t <= 1.0:
        raise ValueError(f"curve parameter t={t} outside [0, 1]")
    h = np.concatenate([points * weights[:, None], weights[:, None]], axis=1)
    s = 1.0 - t
    for r in range(len(weights) - 1, 0, -1):
        h = s * h[:r] + t * h[1 : r + 1]
    return h[0, :-1] / h[0, -1]


def rational_bezier_2d(
    px: tuple[float, ...], pu: tuple[float, ...], w: tuple[float, ...], t: float
) -> tuple[float, float]:
    """Scalar fast path of :func:`rational_bezier` for 2-D points (used on the 200 Hz path).

    Same arithmetic as the array version, on Python floats: about 10x faster for six points.
    """
    hx = [x * wi for x, wi in zip(px, w)]
    hu = [u * wi for u, wi in zip(pu, w)]
    hw = list(w)
    s = 1.0 - t
    for r in range(len(hw) - 1, 0, -1):
        for i in range(r):
            hx[i] = s * hx[i] + t * hx[i + 1]
            hu[i] = s * hu[i] + t * hu[i + 1]
            hw[i] = s * hw[i] + t * hw[i + 1]
    return hx[0] / hw[0], hu[0] / hw[0]


def rational_bezier_bernstein(points: np.ndarray, weights: np.ndarray, t: float) -> np.ndarray:
    """The same curve from the Bernstein-polynomial formula (reference for tests)."""
    points = np.asarray(points, dtype=float)
    weights = np.asarray(weights, dtype=float)
    _check(points, weights)
    n = len(weights) - 1
    b = np.array([math.comb(n, i) * t**i * (1.0 - t) ** (n - i) for i in range(n + 1)])
    bw = b * weights
    return (bw[:, None] * points).sum(axis=0) / bw.sum()
