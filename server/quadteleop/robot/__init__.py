"""Stoch 2 robot model: parameters, five-bar kinematics, work-space and URDF generation."""

from quadteleop.robot.kinematics import (
    FiveBarKinematics,
    UnreachableError,
    Workspace,
    leg_fk_3d,
    leg_ik_3d,
)
from quadteleop.robot.params import DEFAULT_PARAMS, LEG_DELTA, LEG_FRONT, LEG_NAMES, Stoch2Params

__all__ = [
    "DEFAULT_PARAMS",
    "FiveBarKinematics",
    "LEG_DELTA",
    "LEG_FRONT",
    "LEG_NAMES",
    "Stoch2Params",
    "UnreachableError",
    "Workspace",
    "leg_fk_3d",
    "leg_ik_3d",
]
