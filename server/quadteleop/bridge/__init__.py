"""Backends: the interface every robot (simulated or real) implements."""

from quadteleop.bridge.interface import FALL_HEIGHT, FALL_TILT, Backend, RobotState, is_fallen

__all__ = ["Backend", "FALL_HEIGHT", "FALL_TILT", "RobotState", "is_fallen"]
