"""The gait controller: a normalised command (v̂, r̂) → 12 joint targets, once per control tick.

Pipeline per tick (200 Hz, no I/O, no allocation beyond a few small tuples)::

    (v̂, r̂) → physical command (speed, curvature) → per-leg plane angle ψ_i and step sl_i
           → foot point on the leg's trajectory at its gait phase (trot: fl+br, fr+bl
             half a cycle apart) → 3-D foot in the hip frame → IK → joint targets

A command change takes effect at the very next tick and keeps the gait phase: this is the
naive behaviour the learned command filter exists to make safe.

Speed calibration: the kinematic stride is ``s = v / (2 f)``; how fast the body really goes
depends on the foot path (a swing that hooks back at lift-off and touch-down pushes extra).
Each library carries ``stride_gain`` = (backwards, forwards) factors on ``s`` and a
``turn_gain`` on the curvature, measured by :func:`quadteleop.sim.calibrate.calibrate_gait`
so that v̂ = ±0.5 walks at ±0.3 m/s and (0.5, 0.5) turns at the commanded yaw rate.

Standing: the controller starts standing (every foot under its hip on the stance line).
A v̂ outside the dead-band ``|v̂| < STAND_DEADBAND`` starts the trot; after a zero v̂ for one whole cycle (the robot steps in place
meanwhile) it stops at the next half-cycle boundary, where every foot is on the ground
under its hip.

Example::

    >>> ctl = GaitController("bezier")
    >>> q = ctl.step(0.5, 0.0)   # 12 joint targets (rad), order of MOTOR_JOINTS
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from quadteleop.gait.commands import R_MIN, V_MAX, check_command
from quadteleop.gait.library import TrajectoryLibrary
from quadteleop.gait.planes import leg_planes
from quadteleop.gait.trajectory import STANCE_U, bezier_foot, elliptic_foot
from quadteleop.robot.kinematics import FiveBarKinematics, leg_ik_3d, leg_motor_targets
from quadteleop.robot.params import DEFAULT_PARAMS, LEG_NAMES, Stoch2Params

GAIT_FREQUENCY = 2.5  # Hz, trot cycle
CONTROL_DT = 0.005  # s, 200 Hz
#: phase offset of each leg in the trot
TROT_OFFSETS = {"fl": 0.0, "br": 0.0, "fr": 0.5, "bl": 0.5}
MODELS_DIR = Path(__file__).resolve().parents[3] / "models"
LEARNED_LIBRARY = MODELS_DIR / "gait" / "learned.json"
UNIT_LIBRARY = MODELS_DIR / "gait" / "unit.json"
#: |v̂| below this counts as zero: the robot stands. A smoothed or filtered command that
#: decays towards zero (1e-15 after a filter's exponential tail) must stop the robot, not
#: leave it stepping and creeping forever.
STAND_DEADBAND = 0.01
#: Largest curvature (1/m) given to the leg planes: a 0.15 m radius, well outside the chassis.
MAX_CURVATURE = 1.0 / 0.15
#: The gait used when none is named: the ARS-learned library once it ships.
DEFAULT_GAIT = "learned" if LEARNED_LIBRARY.exists() else "bezier"


def resolve_gait(gait: str | Path | TrajectoryLibrary) -> tuple[str, TrajectoryLibrary | None]:
    """Turn a ``--gait`` value into (kind, library).

    ``elliptic`` (the baseline, no library), ``bezier`` (the shipped unit-weight library),
    ``learned`` (the shipped ARS library) or a path to a library file.
    """
    if isinstance(gait, TrajectoryLibrary):
        return "bezier", gait
    name = str(gait)
    if name == "elliptic":
        return "elliptic", None
    if name == "bezier":
        return "bezier", TrajectoryLibrary.load(UNIT_LIBRARY)
    if name == "learned":
        return "bezier", TrajectoryLibrary.load(LEARNED_LIBRARY)
    return "bezier", TrajectoryLibrary.load(name)


class GaitController:
    """Trot gait generator with per-leg Bézier (or elliptic) foot paths and five-bar IK."""

    def __init__(
        self,
        gait: str | Path | TrajectoryLibrary = "bezier",
        frequency: float = GAIT_FREQUENCY,
        params: Stoch2Params = DEFAULT_PARAMS,
        stride_gain: tuple[float, float] | None = None,
        turn_gain: float | None = None,
    ) -> None:
        self.kind, self.library = resolve_gait(gait)
        self.frequency = frequency
        self.params = params
        if stride_gain is None:
            stride_gain = self.library.stride_gain if self.library is not None else (1.0, 1.0)
        #: (backwards, forwards) multipliers on the kinematic stride, from calibration
        self.stride_gain = (float(stride_gain[0]), float(stride_gain[1]))
        if turn_gain is None:
            turn_gain = self.library.turn_gain if self.library is not None else 1.0
        #: multiplier on the commanded curvature used for the leg planes, from calibration
        self.turn_gain = float(turn_gain)
        self.kin = FiveBarKinematics(params.leg)
        self._cached_cmd: tuple[float, float] | None = None
        self._cached: list[tuple[float, float, tuple[float, ...]]] = []
        self.standing_targets = self._standing_targets()
        self.reset()

    def reset(self) -> None:
        """Back to standing at phase 0."""
        self.phase = 0.0
        self.walking = False
        self._idle_time = 0.0

    def _standing_targets(self) -> np.ndarray:
        abd, sol = leg_ik_3d((0.0, 0.0, STANCE_U), self.kin, self.params)
        return np.array([abd, sol.motor1, sol.motor2] * len(LEG_NAMES))

    def _legs_for(self, v_hat: float, r_hat: float) -> list[tuple[float, float, tuple[float, ...]]]:
        """Per leg (ψ_i, sl_i, weights) for a command; cached while the command is unchanged."""
        cmd = (v_hat, r_hat)
        if cmd != self._cached_cmd:
            gain = self.stride_gain[1] if v_hat >= 0 else self.stride_gain[0]
            stride = gain * V_MAX * v_hat / (2.0 * self.frequency)
            kappa = max(-MAX_CURVATURE, min(MAX_CURVATURE, self.turn_gain * r_hat / R_MIN))
            planes = leg_planes(stride, kappa, self.params)
            if self.library is not None:
                w = self.library.weights_at(v_hat, r_hat)
                weights = [tuple(float(x) for x in w[k]) for k in range(len(LEG_NAMES))]
            else:
                weights = [()] * len(LEG_NAMES)
            self._cached = [(*planes[leg], weights[k]) for k, leg in enumerate(LEG_NAMES)]
            self._cached_cmd = cmd
        return self._cached

    def foot_targets(self, v_hat: float, r_hat: float) -> list[tuple[float, float, float]]:
        """Feet (x, y, z) in each hip frame (m) for a command at the current phase."""
        feet = []
        for k, (psi, sl, weights) in enumerate(self._legs_for(v_hat, r_hat)):
            if not self.walking:
                feet.append((0.0, 0.0, STANCE_U))
                continue
            ph = (self.phase + TROT_OFFSETS[LEG_NAMES[k]]) % 1.0
            if self.kind == "elliptic":
                x, u = elliptic_foot(ph, sl)
            else:
                x, u = bezier_foot(ph, sl, weights)
            feet.append((x * math.cos(psi), x * math.sin(psi), u))
        return feet

    def step(self, v_hat: float, r_hat: float, dt: float = CONTROL_DT) -> np.ndarray:
        """Advance the gait by ``dt`` seconds and return the 12 joint targets (rad).

        Raises ``ValueError`` for a command that is not finite or outside [-1, 1]; the
        controller's state is unchanged then.
        """
        check_command(v_hat, r_hat)
        v_hat, r_hat = float(v_hat), float(r_hat)
        if abs(v_hat) < STAND_DEADBAND:
            v_hat = 0.0
        moving = v_hat != 0.0
        if moving and not self.walking:
            self.walking, self.phase = True, 0.0
        targets = self._targets(v_hat, r_hat)
        if self.walking:
            self._idle_time = 0.0 if moving else self._idle_time + dt
            old = self.phase
            self.phase = (self.phase + self.frequency * dt) % 1.0
            crossed = (old < 0.5 <= self.phase) or self.phase < old
            if self._idle_time >= 1.0 / self.frequency and crossed:
                self.walking = False
        return targets

    def _targets(self, v_hat: float, r_hat: float) -> np.ndarray:
        q: list[float] = []
        limit = self.params.abd_limit
        for foot in self.foot_targets(v_hat, r_hat):
            q.extend(leg_motor_targets(foot, self.kin, limit))
        return np.array(q)
