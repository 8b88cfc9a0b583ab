"""Gait generation: rational Bézier foot paths, per-leg planes, the trajectory library, the controller."""

from quadteleop.gait.commands import R_MIN, V_MAX, W_MAX, PhysicalCommand, to_physical
from quadteleop.gait.controller import CONTROL_DT, GAIT_FREQUENCY, GaitController
from quadteleop.gait.library import TrajectoryLibrary

__all__ = [
    "CONTROL_DT",
    "GAIT_FREQUENCY",
    "GaitController",
    "PhysicalCommand",
    "R_MIN",
    "TrajectoryLibrary",
    "V_MAX",
    "W_MAX",
    "to_physical",
]
