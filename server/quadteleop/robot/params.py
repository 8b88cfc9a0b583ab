"""The one parameter set that describes Stoch 2: body, legs, motors and gait constants.

Frames used throughout the project:

* **world**: z up, gravity along -z.
* **base**: x forward, y left, z up, origin at the chassis centre.
* **hip** (one per leg): origin on the leg's abduction axis, axes parallel to the base.
* **leg plane**: the plane swept by the five-bar; 2-D coordinates (x forward, u up) with the
  origin on the abduction axis. At zero abduction the leg plane is the hip frame's x-z plane.

All lengths are in metres, angles in radians, masses in kilograms.
"""

from __future__ import annotations

from dataclasses import dataclass, field

#: Leg names in the order used for every per-leg array in the project.
LEG_NAMES: tuple[str, str, str, str] = ("fl", "fr", "bl", "br")

#: The paper's delta_i: +1 for the left legs, -1 for the right legs.
LEG_DELTA: dict[str, int] = {"fl": 1, "fr": -1, "bl": 1, "br": -1}

#: +1 for the front legs, -1 for the back legs.
LEG_FRONT: dict[str, int] = {"fl": 1, "fr": 1, "bl": -1, "br": -1}


@dataclass(frozen=True)
class FiveBarParams:
    """Link lengths and motor placement of one five-bar leg, in the leg plane.

    Motor 1 sits ``motor_drop`` below the abduction axis and drives the upper link ``l1``;
    the lower link ``l2`` runs from the knee to the foot. Motor 2 sits ``motor_spacing``
    in front of motor 1 and drives the crank ``l4``; the coupler ``l5`` joins the crank to
    the lower link at ``coupler_offset`` from the knee, on a ray turned by
    ``-coupler_angle`` from the knee-to-foot direction.
    """

    l1: float = 0.12
    l2: float = 0.15015
    l4: float = 0.04
    l5: float = 0.15501
    coupler_offset: float = 0.04
    coupler_angle: float = 0.2532
    motor_spacing: float = 0.035
    motor_drop: float = 0.035


@dataclass(frozen=True)
class WorkspaceParams:
    """The trapezoidal work-space of a foot in the leg plane (u measured from the abduction axis).

    A point (x, u) is inside when ``u_min <= u <= u_max`` and
    ``|x| <= -(u + edge_offset) / edge_slope``.
    """

    u_min: float = -0.245
    u_max: float = -0.145
    edge_offset: float = 0.01276
    edge_slope: float = 1.9737


@dataclass(frozen=True)
class MassParams:
    """Link masses (kg), chosen so that the whole robot weighs about 5.2 kg."""

    base: float = 2.2
    hip: float = 0.5  # abduction housing with the two hip motors
    upper: float = 0.08
    lower: float = 0.10
    crank: float = 0.02
    coupler: float = 0.05

    @property
    def leg(self) -> float:
        return self.hip + self.upper + self.lower + self.crank + self.coupler

    @property
    def total(self) -> float:
        return self.base + 4 * self.leg


@dataclass(frozen=True)
class Stoch2Params:
    """Every number of the robot model in one place; the URDF is generated from it."""

    body_length: float = 0.24  # L in the paper's turning formulas
    body_width: float = 0.12  # W in the paper's turning formulas
    chassis_size: tuple[float, float, float] = (0.30, 0.17, 0.07)  # collision box of the base
    hip_x: float = 0.135  # abduction axes at (+-hip_x, +-hip_y) in the base frame
    hip_y: float = 0.12
    foot_radius: float = 0.02
    leg: FiveBarParams = field(default_factory=FiveBarParams)
    workspace: WorkspaceParams = field(default_factory=WorkspaceParams)
    mass: MassParams = field(default_factory=MassParams)
    # Actuators
    torque_limit: float = 7.0  # N m, every motor
    #: Reflected rotor inertia of a geared motor (kg m^2), lumped into the inertia of the
    #: driven link about the joint axis. Besides being real, it keeps the explicit PD
    #: torque loop stable on the light crank at the physics step.
    rotor_inertia: float = 5e-4
    abd_limit: float = 0.5  # rad, |abduction|
    motor_velocity_limit: float = 30.0  # rad/s
    foot_friction: float = 0.6


def hip_position(params: Stoch2Params, leg: str) -> tuple[float, float, float]:
    """Position (m) of a leg's abduction axis in the base frame."""
    sx = params.hip_x * LEG_FRONT[leg]
    sy = params.hip_y * LEG_DELTA[leg]
    return (sx, sy, 0.0)


DEFAULT_PARAMS = Stoch2Params()
