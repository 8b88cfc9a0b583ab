"""Foot trajectories in a leg's (turned) plane: the Bézier swing/stance and the elliptic baseline.

Coordinates are (x, u) in the leg plane (x along the step direction, u up, metres from the
abduction axis). One gait cycle is a phase in [0, 1): swing for [0, 0.5), stance for
[0.5, 1). A foot with step length ``sl`` swings from ``-sl/2`` to ``+sl/2`` and then sweeps
back along the stance line; a negative ``sl`` walks backwards (the curve is mirrored in x).

* **Swing (Bézier)**: the 6-point rational Bézier on the work-space boundary of
  ``SWING_X``/``SWING_U`` with its end points moved to ∓sl/2; the weights shape it.
* **Stance**: the straight line ``u = STANCE_U`` between the two end points, at constant speed.
* **Elliptic (baseline)**: the paper's default trajectory: a half ellipse with the same end
  points, and the same foot clearance as the unit-weight Bézier swing.
"""

from __future__ import annotations

import math

import numpy as np

from quadteleop.gait.bezier import rational_bezier_2d
from quadteleop.robot.kinematics import Workspace

#: Swing control points (m) in the leg plane, P0..P5, on the trapezoid's boundary.
SWING_X: tuple[float, ...] = (-0.068, -0.115, -0.065, 0.065, 0.115, 0.068)
SWING_U: tuple[float, ...] = (-0.243, -0.243, -0.145, -0.145, -0.243, -0.243)
STANCE_U = -0.243
#: Largest |step length| (m) that keeps the end points inside the trapezoid.
MAX_STEP = 2.0 * Workspace().half_width(STANCE_U) - 1e-4
SWING_FRACTION = 0.5
UNIT_WEIGHTS: tuple[float, ...] = (1.0,) * 6


def swing_control_points(sl: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Control points (xs, us) of the swing for step length ``sl`` (m, sign = direction)."""
    sgn = -1.0 if sl < 0 else 1.0
    half = min(abs(sl), MAX_STEP) / 2.0
    xs = (-half,) + SWING_X[1:-1] + (half,)
    return tuple(sgn * x for x in xs), SWING_U


def unit_swing_clearance() -> float:
    """Peak height (m) of the unit-weight swing above the stance line (at t = 0.5)."""
    _, u = rational_bezier_2d(SWING_X, SWING_U, UNIT_WEIGHTS, 0.5)
    return u - STANCE_U


ELLIPSE_HEIGHT = unit_swing_clearance()


def clamp_step(sl: float) -> float:
    """Clip a step length (m) to what the work-space allows."""
    return max(-MAX_STEP, min(MAX_STEP, sl))


def bezier_foot(phase: float, sl: float, weights: tuple[float, ...]) -> tuple[float, float]:
    """Foot (x, u) at gait ``phase`` in [0, 1) on the Bézier swing / straight stance."""
    sl = clamp_step(sl)
    if phase < SWING_FRACTION:
        xs, us = swing_control_points(sl)
        return rational_bezier_2d(xs, us, weights, phase / SWING_FRACTION)
    s = (phase - SWING_FRACTION) / (1.0 - SWING_FRACTION)
    return (sl / 2.0) * (1.0 - 2.0 * s), STANCE_U


def elliptic_foot(phase: float, sl: float, height: float = ELLIPSE_HEIGHT) -> tuple[float, float]:
    """Foot (x, u) at gait ``phase`` on the elliptic baseline trajectory."""
    sl = clamp_step(sl)
    if phase < SWING_FRACTION:
        a = math.pi * phase / SWING_FRACTION
        return -(sl / 2.0) * math.cos(a), STANCE_U + height * math.sin(a)
    s = (phase - SWING_FRACTION) / (1.0 - SWING_FRACTION)
    return (sl / 2.0) * (1.0 - 2.0 * s), STANCE_U


def sample_swing(sl: float, weights: tuple[float, ...], n: int = 200) -> np.ndarray:
    """(n, 2) points of a swing curve, for plots and tests."""
    xs, us = swing_control_points(sl)
    return np.array([rational_bezier_2d(xs, us, weights, t) for t in np.linspace(0, 1, n)])
