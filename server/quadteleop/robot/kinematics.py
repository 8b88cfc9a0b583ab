"""Five-bar leg kinematics in the leg plane, 3-D inverse kinematics with abduction, work-space.

The planar five-bar (see :class:`~quadteleop.robot.params.FiveBarParams`)::

        A (motor 1) ---- B (motor 2)          A = (0, -motor_drop), B = A + (motor_spacing, 0)
         \\              |
          l1             l4 (crank)
           \\             D
            K (knee)     /
             \\ C ------ l5 (coupler)         C on the lower link, coupler_offset from K
              \\
               l2
                F (foot)

Angles in the leg plane are measured counter-clockwise from +x (forward) in the (x, u) plane.
Motor joint angles (what the URDF and the backends use) are zero when the driven link points
straight down: ``joint = planar_angle + pi/2``. The knee bends backwards.

Example::

    >>> kin = FiveBarKinematics()
    >>> sol = kin.ik(0.02, -0.22)
    >>> x, u = kin.fk(sol.motor1, sol.motor2)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadteleop.robot.params import DEFAULT_PARAMS, FiveBarParams, Stoch2Params, WorkspaceParams

HALF_PI = 0.5 * math.pi


class UnreachableError(ValueError):
    """A foot target that the leg cannot reach (outside the five-bar's reach or joint limits)."""


@dataclass(frozen=True)
class LegSolution:
    """One five-bar configuration. Motor angles in joint convention, passive angles relative."""

    motor1: float  # rad, upper link, 0 = pointing down
    motor2: float  # rad, crank, 0 = pointing down
    knee: float  # rad, lower link relative to the upper link (passive)
    coupler: float  # rad, coupler relative to the crank (passive)


def _two_link_ik(px: float, pu: float, a: float, b: float, elbow: float) -> float:
    """Angle of the first link of a 2R chain (lengths a, b) whose tip reaches (px, pu)."""
    d = math.hypot(px, pu)
    if d > a + b or d < abs(a - b) or d == 0.0:
        raise UnreachableError(
            f"point ({px:.4f}, {pu:.4f}) m is {d:.4f} m from the joint; "
            f"a {a:.4f}/{b:.4f} m chain reaches {abs(a - b):.4f} to {a + b:.4f} m"
        )
    c = (d * d + a * a - b * b) / (2.0 * a * d)
    return math.atan2(pu, px) + elbow * math.acos(max(-1.0, min(1.0, c)))


def _circle_intersection(
    p0: tuple[float, float], r0: float, p1: tuple[float, float], r1: float, side: float
) -> tuple[float, float]:
    """Intersection of two circles; ``side`` (+1/-1) picks the point left/right of p0->p1."""
    dx, du = p1[0] - p0[0], p1[1] - p0[1]
    d = math.hypot(dx, du)
    if d > r0 + r1 or d < abs(r0 - r1) or d == 0.0:
        raise UnreachableError(f"five-bar cannot close: joints {d:.4f} m apart")
    a = (r0 * r0 - r1 * r1 + d * d) / (2.0 * d)
    h = math.sqrt(max(r0 * r0 - a * a, 0.0))
    mx, mu = p0[0] + a * dx / d, p0[1] + a * du / d
    return (mx - side * h * du / d, mu + side * h * dx / d)


class FiveBarKinematics:
    """Forward and inverse kinematics of one planar five-bar leg (leg-plane frame)."""

    #: branch of the upper 2R chain (-1: knee behind the hip-foot line)
    KNEE_BRANCH = -1.0
    #: branch of the crank/coupler chain
    CRANK_BRANCH = 1.0

    def __init__(self, leg: FiveBarParams | None = None) -> None:
        self.p = leg or DEFAULT_PARAMS.leg
        self.a = (0.0, -self.p.motor_drop)
        self.b = (self.p.motor_spacing, -self.p.motor_drop)
        # Which side of D->K the coupler point C lies on (cross(K-D, C-D) > 0: left), fixed by
        # the assembly mode; FK picks the circle intersection on that side.
        self._c_side = self._coupler_side(0.0, -0.2)

    # -- inverse -------------------------------------------------------------------------
    def _points(self, x: float, u: float, passive: bool = True) -> tuple[float, ...]:
        """Planar absolute angles (upper, lower, crank, coupler) for a foot at (x, u).

        With ``passive=False`` the coupler angle is not computed (returned as nan).
        """
        p = self.p
        ax, au = self.a
        q1 = _two_link_ik(x - ax, u - au, p.l1, p.l2, self.KNEE_BRANCH)
        kx, ku = ax + p.l1 * math.cos(q1), au + p.l1 * math.sin(q1)
        lower = math.atan2(u - ku, x - kx)
        ca = lower - p.coupler_angle
        cx, cu = kx + p.coupler_offset * math.cos(ca), ku + p.coupler_offset * math.sin(ca)
        bx, bu = self.b
        q2 = _two_link_ik(cx - bx, cu - bu, p.l4, p.l5, self.CRANK_BRANCH)
        if not passive:
            return q1, lower, q2, math.nan
        dx, du = bx + p.l4 * math.cos(q2), bu + p.l4 * math.sin(q2)
        coupler = math.atan2(cu - du, cx - dx)
        return q1, lower, q2, coupler

    def motor_angles(self, x: float, u: float) -> tuple[float, float]:
        """Just the two motor angles (joint convention) for a foot at (x, u): the 200 Hz path."""
        q1, _, q2, _ = self._points(x, u, passive=False)
        return _wrap(q1 + HALF_PI), _wrap(q2 + HALF_PI)

    def _coupler_side(self, x: float, u: float) -> float:
        q1, lower, q2, _ = self._points(x, u)
        p = self.p
        k = (self.a[0] + p.l1 * math.cos(q1), self.a[1] + p.l1 * math.sin(q1))
        d = (self.b[0] + p.l4 * math.cos(q2), self.b[1] + p.l4 * math.sin(q2))
        ca = lower - p.coupler_angle
        c = (k[0] + p.coupler_offset * math.cos(ca), k[1] + p.coupler_offset * math.sin(ca))
        cross = (k[0] - d[0]) * (c[1] - d[1]) - (k[1] - d[1]) * (c[0] - d[0])
        return 1.0 if cross > 0 else -1.0

    def ik(self, x: float, u: float) -> LegSolution:
        """Motor and passive joint angles (rad) that put the foot at (x, u) in the leg plane.

        Raises :class:`UnreachableError` if the point cannot be reached.
        """
        if not (math.isfinite(x) and math.isfinite(u)):
            raise UnreachableError(f"foot target ({x}, {u}) is not finite")
        q1, lower, q2, coupler = self._points(x, u)
        return LegSolution(
            motor1=_wrap(q1 + HALF_PI),
            motor2=_wrap(q2 + HALF_PI),
            knee=_wrap(lower - q1),
            coupler=_wrap(coupler - q2),
        )

    # -- forward -------------------------------------------------------------------------
    def fk(self, motor1: float, motor2: float) -> tuple[float, float]:
        """Foot position (x, u) in the leg plane for the two motor angles (joint convention)."""
        p = self.p
        q1, q2 = motor1 - HALF_PI, motor2 - HALF_PI
        k = (self.a[0] + p.l1 * math.cos(q1), self.a[1] + p.l1 * math.sin(q1))
        d = (self.b[0] + p.l4 * math.cos(q2), self.b[1] + p.l4 * math.sin(q2))
        # C is coupler_offset from K and l5 from D; the assembly mode fixes the side.
        c = _circle_intersection(d, p.l5, k, p.coupler_offset, self._c_side)
        lower = math.atan2(c[1] - k[1], c[0] - k[0]) + p.coupler_angle
        return (k[0] + p.l2 * math.cos(lower), k[1] + p.l2 * math.sin(lower))


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class Workspace:
    """The trapezoidal work-space of a foot in the leg plane."""

    def __init__(self, ws: WorkspaceParams | None = None) -> None:
        self.p = ws or DEFAULT_PARAMS.workspace

    def half_width(self, u: float) -> float:
        """Largest |x| (m) allowed at height u (m)."""
        return -(u + self.p.edge_offset) / self.p.edge_slope

    def contains(self, x: float, u: float, tol: float = 1e-9) -> bool:
        """True if (x, u) lies inside the trapezoid (boundary included, within ``tol``)."""
        if u < self.p.u_min - tol or u > self.p.u_max + tol:
            return False
        return abs(x) <= self.half_width(u) + tol

    def grid(self, n: int = 25) -> np.ndarray:
        """An (m, 2) array of points filling the trapezoid, boundary included."""
        pts = []
        for u in np.linspace(self.p.u_min, self.p.u_max, n):
            hw = self.half_width(float(u))
            for x in np.linspace(-hw, hw, n):
                pts.append((float(x), float(u)))
        return np.asarray(pts)


def _leg_plane_target(
    foot_hip: tuple[float, float, float], abd_limit: float
) -> tuple[float, float, float]:
    """(abduction, x, u): the abduction angle and the leg-plane target of a hip-frame foot."""
    x, y, z = foot_hip
    if not all(math.isfinite(c) for c in (x, y, z)):
        raise UnreachableError(f"foot target {foot_hip} is not finite")
    if z >= 0.0:
        raise UnreachableError(f"foot target {foot_hip} is not below the hip")
    abd = math.atan2(y, -z)
    if abs(abd) > abd_limit:
        raise UnreachableError(
            f"foot target {foot_hip} needs abduction {abd:.3f} rad, limit {abd_limit}"
        )
    return abd, x, -math.hypot(y, z)


def leg_ik_3d(
    foot_hip: tuple[float, float, float],
    kin: FiveBarKinematics | None = None,
    params: Stoch2Params = DEFAULT_PARAMS,
) -> tuple[float, LegSolution]:
    """Abduction angle (rad) and five-bar solution for a foot at ``foot_hip`` (hip frame, m).

    The abduction joint turns the leg plane about the hip's x axis; positive abduction moves
    the foot to the left (+y). ``abd = atan2(y, -z)``; the leg-plane target is
    ``(x, -hypot(y, z))``.
    """
    abd, x, u = _leg_plane_target(foot_hip, params.abd_limit)
    kin = kin or FiveBarKinematics(params.leg)
    return abd, kin.ik(x, u)


def leg_motor_targets(
    foot_hip: tuple[float, float, float],
    kin: FiveBarKinematics,
    abd_limit: float = DEFAULT_PARAMS.abd_limit,
) -> tuple[float, float, float]:
    """(abduction, motor1, motor2) in rad for a foot in the hip frame: :func:`leg_ik_3d` without
    the passive angles, for the control loop. Raises :class:`UnreachableError` likewise."""
    abd, x, u = _leg_plane_target(foot_hip, abd_limit)
    m1, m2 = kin.motor_angles(x, u)
    return abd, m1, m2


def leg_fk_3d(
    abd: float, motor1: float, motor2: float, kin: FiveBarKinematics | None = None
) -> tuple[float, float, float]:
    """Foot position in the hip frame (m) from the abduction and the two motor angles (rad)."""
    kin = kin or FiveBarKinematics()
    x, u = kin.fk(motor1, motor2)
    depth = -u
    return (x, depth * math.sin(abd), -depth * math.cos(abd))
