"""Per-leg trajectory planes and step lengths from the paper's turning formulas.

Paper, section II-B, with ``r`` the turning radius (m, positive right), ``L``/``W`` the chassis
length/width and ``δ = +1`` for left legs, ``-1`` for right legs::

    φ_i  = atan( (L/2) / (|r| + δ_i·sign(r)·W/2) )
    sl_i = v · (|r| + δ_i·sign(r)·W/2) / |r|

``v`` here is the distance the paper's "average speed for one second" stands for. We use
the *stride* ``s = v / (2 f)`` (m): with a trot at ``f`` Hz and a stance of half a cycle, a
foot that sweeps ``s`` back in stance carries the body forward at ``v``. Both formulas are
written in curvature form (``κ = 1/r``) so that ``r → ∞`` (straight) is not a special case:
``sl_i = s·(1 + δ_i·κ·W/2)`` and ``φ_i = atan2(|κ|·L/2, 1 + δ_i·κ·W/2)``.

The angle φ_i is a magnitude. The plane of leg i is turned about the hip's z axis by the
signed angle ``ψ_i = -sign(κ)·front_i·φ_i`` (front_i = +1 front, -1 back): for a right
turn the front feet step towards the right and the back feet towards the left, so that every
foot's stance is tangent to a circle about the turning centre.
"""

from __future__ import annotations

import math

from quadteleop.robot.params import DEFAULT_PARAMS, LEG_DELTA, LEG_FRONT, LEG_NAMES, Stoch2Params


def paper_phi(r: float, delta: int, params: Stoch2Params = DEFAULT_PARAMS) -> float:
    """φ (rad) from the paper's formula for radius ``r`` (m, may be ±inf) and δ = ±1."""
    if r == 0 or math.isnan(r):
        raise ValueError("the paper's φ needs a nonzero radius r (use inf for straight)")
    kappa = 0.0 if math.isinf(r) else 1.0 / r
    return math.atan2(abs(kappa) * params.body_length / 2, 1.0 + delta * kappa * params.body_width / 2)


def paper_step_length(
    v: float, r: float, delta: int, params: Stoch2Params = DEFAULT_PARAMS
) -> float:
    """sl from the paper's formula: ``v·(|r| + δ·sign(r)·W/2)/|r|`` (r may be ±inf)."""
    if r == 0 or math.isnan(r):
        raise ValueError("the paper's step length needs a nonzero radius r (use inf for straight)")
    kappa = 0.0 if math.isinf(r) else 1.0 / r
    return v * (1.0 + delta * kappa * params.body_width / 2)


def leg_planes(
    stride: float, curvature: float, params: Stoch2Params = DEFAULT_PARAMS
) -> dict[str, tuple[float, float]]:
    """Per leg: (signed plane angle ψ_i in rad, step length sl_i in m).

    ``stride`` is the body's stance sweep (m, negative backwards), ``curvature`` in 1/m
    (positive right).
    """
    out = {}
    half_l, half_w = params.body_length / 2, params.body_width / 2
    sgn = (curvature > 0) - (curvature < 0)
    for leg in LEG_NAMES:
        d = LEG_DELTA[leg]
        scale = 1.0 + d * curvature * half_w
        if scale <= 0:
            raise ValueError(f"turn radius {1 / curvature:.3f} m is inside the chassis")
        phi = math.atan2(abs(curvature) * half_l, scale)
        out[leg] = (-sgn * LEG_FRONT[leg] * phi, stride * scale)
    return out
