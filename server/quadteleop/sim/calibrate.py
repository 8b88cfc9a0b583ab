"""Gait calibration: scale stride and turn so that commands walk at their physical meaning.

* stride: two fixed-point passes per direction: walk 5 s at v̂ = ±0.5, r̂ = 0, multiply the
  gain by commanded / measured speed; stored as ``meta["stride_gain"]`` (backwards, forwards).
* turn: then two passes at (v̂, r̂) = (0.5, 0.5), multiplying the curvature gain by
  commanded / measured yaw rate; stored as ``meta["turn_gain"]``. Mirror symmetry makes the
  left turn the same.
"""

from __future__ import annotations

from quadteleop.gait.commands import to_physical
from quadteleop.gait.controller import GaitController
from quadteleop.gait.library import TrajectoryLibrary
from quadteleop.sim.backend import PybulletBackend
from quadteleop.sim.walk import run_walk

CALIBRATION_V = 0.5


def calibrate_gait(
    library: TrajectoryLibrary, passes: int = 2, backend: PybulletBackend | None = None
) -> dict:
    """Measure stride gains (backwards, forwards) and the turn gain for ``library``.

    Returns ``{"stride_gain": [b, f], "turn_gain": k}``; the library is not modified.
    """
    own = backend is None
    sim = backend or PybulletBackend()
    gains, turn = [1.0, 1.0], 1.0

    def walk(v: float, r: float) -> dict:
        ctl = GaitController(library, stride_gain=(gains[0], gains[1]), turn_gain=turn)
        out = run_walk(v, r, 5.0, backend=sim, controller=ctl)
        if out["fell"]:
            raise RuntimeError(f"calibration walk at ({v}, {r}) fell: {out['measured']}")
        return out["measured"]

    try:
        for k, v in enumerate((-CALIBRATION_V, CALIBRATION_V)):
            want = to_physical(v, 0.0).speed_mps
            for _ in range(passes):
                got = walk(v, 0.0)["forward_speed"]
                if got * want <= 0:
                    raise RuntimeError(f"calibration walk at v̂={v} went the wrong way ({got})")
                gains[k] *= want / got
        want_yaw = to_physical(CALIBRATION_V, CALIBRATION_V).yaw_rate
        for _ in range(passes):
            got = walk(CALIBRATION_V, CALIBRATION_V)["yaw_rate"]
            if got * want_yaw <= 0:
                raise RuntimeError(f"calibration turn went the wrong way ({got} rad/s)")
            turn *= want_yaw / got
    finally:
        if own:
            sim.close()
    return {"stride_gain": [gains[0], gains[1]], "turn_gain": turn}
