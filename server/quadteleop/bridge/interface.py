"""The backend interface: what the control loop needs from a robot, simulated or real.

A backend owns one robot. The control loop calls, once per control period (5 ms)::

    backend.send_joint_targets(q)   # 12 motor targets (rad), order of MOTOR_JOINTS
    state = backend.step()          # advance one control period, return the new state

``reset()`` puts the robot back in its standing pose; ``read_state()`` returns the latest
state without advancing. Implementations: :class:`quadteleop.sim.PybulletBackend` (the
embedded default) and, later, the hardware bridge.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

#: |roll| or |pitch| above this (rad) is a fall
FALL_TILT = 0.6
#: base (chassis centre) below this height (m) is a fall; standing height is about 0.26 m
FALL_HEIGHT = 0.12


@dataclass
class RobotState:
    """One snapshot of the robot. World frame z up; angles in rad; SI units."""

    t: float  # s since reset
    base_pos: np.ndarray  # (3,) m, world
    base_quat: np.ndarray  # (4,) x, y, z, w
    base_rpy: np.ndarray  # (3,) roll, pitch, yaw (rad)
    base_lin_vel: np.ndarray  # (3,) m/s, world
    base_ang_vel: np.ndarray  # (3,) rad/s, world
    joint_pos: np.ndarray  # (12,) rad
    joint_vel: np.ndarray  # (12,) rad/s
    joint_torque: np.ndarray  # (12,) N m, applied (after the torque limit)
    foot_contacts: np.ndarray  # (4,) bool, legs in LEG_NAMES order
    energy: float  # J, sum over motors of |ω τ| Δt during the last control period
    fell: bool

    def heading_velocity(self) -> tuple[float, float]:
        """Base velocity (m/s) in the yaw-aligned heading frame: (forward, lateral-left)."""
        c, s = np.cos(self.base_rpy[2]), np.sin(self.base_rpy[2])
        vx, vy = self.base_lin_vel[0], self.base_lin_vel[1]
        return float(c * vx + s * vy), float(-s * vx + c * vy)


def is_fallen(rpy: np.ndarray, height: float) -> bool:
    """The fall rule: |roll| or |pitch| > FALL_TILT rad, or base height < FALL_HEIGHT m."""
    return bool(abs(rpy[0]) > FALL_TILT or abs(rpy[1]) > FALL_TILT or height < FALL_HEIGHT)


@runtime_checkable
class Backend(Protocol):
    """A robot the control loop can drive."""

    control_dt: float

    def reset(self) -> RobotState: ...

    def send_joint_targets(self, q: np.ndarray) -> None: ...

    def step(self) -> RobotState: ...

    def read_state(self) -> RobotState: ...

    def close(self) -> None: ...
