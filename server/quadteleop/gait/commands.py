"""The command space: normalised joystick commands (v̂, r̂) and their physical meaning.

* ``v̂ ∈ [-1, 1]``: forward speed, ``v = v̂ · V_MAX`` with ``V_MAX = 0.6 m/s`` (negative: backwards).
* ``r̂ ∈ [-1, 1]``: turning, positive turns right (the paper's convention). ``r̂`` sets the path
  *curvature* linearly, ``κ = r̂ / R_MIN`` (1/m, positive to the right), so ``r̂ = 0`` is straight
  ahead (infinite radius) with no singularity. ``|r̂| = 1`` is the tightest turn, radius
  ``R_MIN = V_MAX / W_MAX = 0.2865 m`` with ``W_MAX = 2π/3 rad/s``: at full speed that is the
  paper's 2π/3 rad/s.
* The radius the paper's formulas use is ``r = 1/κ = R_MIN / r̂`` (signed, right positive).
* Yaw rate, reported in the base frame's z-up (counter-clockwise positive, REP-103) convention:
  ``yaw_rate = -v · κ``, so a right turn forwards has a negative yaw rate.
* ``v̂ = 0`` means stand (or step in place): speed and yaw rate are zero whatever ``r̂`` is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

V_MAX = 0.6  # m/s at |v̂| = 1
W_MAX = 2.0 * math.pi / 3.0  # rad/s at |v̂| = |r̂| = 1
R_MIN = V_MAX / W_MAX  # m, tightest turning radius (|r̂| = 1)


@dataclass(frozen=True)
class PhysicalCommand:
    """What a normalised command asks of the robot, in SI units."""

    v_hat: float
    r_hat: float
    speed_mps: float  # forward speed, m/s
    curvature: float  # 1/m, positive turns right
    radius_m: float  # signed radius (m), inf when straight
    yaw_rate: float  # rad/s, z-up (counter-clockwise positive)

    def as_dict(self) -> dict[str, float | None]:
        return {
            "v": self.v_hat,
            "r": self.r_hat,
            "speed_mps": self.speed_mps,
            "yaw_rate": self.yaw_rate,
            "radius_m": None if math.isinf(self.radius_m) else self.radius_m,
        }


def check_command(v_hat: float, r_hat: float) -> None:
    """Raise ``ValueError`` unless both are finite numbers in [-1, 1]."""
    for name, val in (("v", v_hat), ("r", r_hat)):
        if not isinstance(val, (int, float)) or not math.isfinite(val):
            raise ValueError(f"command {name}={val!r} is not a finite number")
        if abs(val) > 1.0 + 1e-9:
            raise ValueError(f"command {name}={val} outside the normalised range [-1, 1]")


def to_physical(v_hat: float, r_hat: float) -> PhysicalCommand:
    """Map a normalised command to speed (m/s), curvature (1/m), radius (m) and yaw rate (rad/s)."""
    check_command(v_hat, r_hat)
    speed = V_MAX * v_hat
    kappa = r_hat / R_MIN
    radius = math.inf if r_hat == 0 else 1.0 / kappa
    return PhysicalCommand(float(v_hat), float(r_hat), speed, kappa, radius, -speed * kappa)
