"""The pybullet simulator backend and its measurements."""

from quadteleop.sim.backend import CONTROL_DT, PHYSICS_DT, PybulletBackend

__all__ = ["CONTROL_DT", "PHYSICS_DT", "PybulletBackend"]
