"""The pybullet simulator backend (the embedded default robot).

* pybullet ``DIRECT`` (headless) by default, ``GUI`` on request; one physics client per backend.
* Physics step ``PHYSICS_DT = 1/600 s`` (1.67 ms, within the 2 ms the model needs), three
  sub-steps per 5 ms control period (200 Hz).
* Each five-bar loop is closed by a point-to-point constraint between the coupler's tip
  and the lower link; passive joints are free (their default velocity motors get zero force).
* Motors: PD in torque mode, recomputed every physics sub-step like a motor driver's inner
  loop, ``τ = clip(kp (q* - q) - kd q̇, ±torque_limit)``.
* Ground: a static plane, foot friction 0.6.
* Solver: ``SOLVER_ITERATIONS`` = 10 iterations per step, each with ``SOLVER_INNER_ITERATIONS``
  = 2 passes over the non-contact rows (the loop closures), which converge more slowly than
  the contacts (``quadteleop bench sim-solver`` compares settings with a 50-iteration walk).
* ``step()`` starts its first PD sub-step from the joint states that the last
  ``read_state()`` (called by ``reset`` and ``step``) fetched: code that moves the pybullet
  state by hand must call ``read_state()`` before the next ``step()``.

Example::

    >>> sim = PybulletBackend()
    >>> state = sim.reset()
    >>> sim.send_joint_targets(state.joint_pos)
    >>> state = sim.step()
"""

from __future__ import annotations

import math
import time
from functools import lru_cache
from pathlib import Path

import numpy as np
import pybullet as pb

from quadteleop.bridge.interface import RobotState, is_fallen
from quadteleop.gait.trajectory import STANCE_U
from quadteleop.robot.kinematics import FiveBarKinematics, leg_ik_3d
from quadteleop.robot.params import DEFAULT_PARAMS, LEG_NAMES, Stoch2Params
from quadteleop.robot.urdf import MOTOR_JOINTS, coupler_points, joint_ranges, write_urdf

PHYSICS_DT = 1.0 / 600.0
CONTROL_DT = 0.005
SUBSTEPS = round(CONTROL_DT / PHYSICS_DT)
KP = 60.0  # N m / rad
KD = 1.0  # N m s / rad
LOOP_MAX_FORCE = 400.0  # N, loop-closure constraint
#: Constraint-solver iterations per physics step (pybullet's default is 50), and the inner
#: iterations on the non-contact rows (the four loop closures) within each. 10 x 2 tracks a
#: 50-iteration reference more closely than 20 plain iterations and costs less (README
#: "Simulator": the loop-closure rows converge slowly; contacts need few passes).
SOLVER_ITERATIONS = 10
SOLVER_INNER_ITERATIONS = 2


def check_options(friction=None, torque_limit=None, solver_iterations=SOLVER_ITERATIONS,
                  solver_inner_iterations=SOLVER_INNER_ITERATIONS, **_) -> None:
    """Raise ``ValueError`` for backend options that make no physical sense (callers that
    build backends in worker processes check here first, in their own process)."""
    if int(solver_iterations) < 1 or int(solver_inner_iterations) < 1:
        raise ValueError("solver iterations must be at least 1")
    for name, val in (("friction", friction), ("torque_limit", torque_limit)):
        if val is not None and not (math.isfinite(val) and val > 0):
            raise ValueError(f"{name} must be a positive number, got {val}")


@lru_cache(maxsize=4)
def _urdf_path(params: Stoch2Params) -> Path:
    return write_urdf(None, params)


class PybulletBackend:
    """Stoch 2 in pybullet, implementing :class:`quadteleop.bridge.Backend`."""

    def __init__(
        self,
        gui: bool = False,
        params: Stoch2Params = DEFAULT_PARAMS,
        kp: float = KP,
        kd: float = KD,
        torque_limit: float | None = None,
        friction: float | None = None,
        profile: bool = False,
        solver_iterations: int = SOLVER_ITERATIONS,
        solver_inner_iterations: int = SOLVER_INNER_ITERATIONS,
    ) -> None:
        check_options(friction=friction, torque_limit=torque_limit,
                      solver_iterations=solver_iterations,
                      solver_inner_iterations=solver_inner_iterations)
        self._solver = (int(solver_iterations), int(solver_inner_iterations))
        self.params = params
        self.control_dt = CONTROL_DT
        self.physics_dt = PHYSICS_DT
        self.kp, self.kd = float(kp), float(kd)
        self.torque_limit = float(torque_limit if torque_limit is not None else params.torque_limit)
        self.friction = float(friction if friction is not None else params.foot_friction)
        self._cid = pb.connect(pb.GUI if gui else pb.DIRECT)
        if self._cid < 0:
            raise RuntimeError("could not start a pybullet physics client")
        self._kin = FiveBarKinematics(params.leg)
        #: with ``profile=True``, wall seconds spent inside pybullet's stepSimulation
        self.physics_seconds = 0.0
        self._profile = profile
        self._build()
        self._targets = self._stand_targets.copy()
        self._joint_states = None  # cached by read_state for the next step's first sub-step
        self._t = 0.0
        self._energy = 0.0
        self._fell = False

    # -- construction ----------------------------------------------------------------------
    def _build(self) -> None:
        c = self._cid
        pb.resetSimulation(physicsClientId=c)
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        pb.setPhysicsEngineParameter(
            fixedTimeStep=PHYSICS_DT,
            numSolverIterations=self._solver[0],
            numNonContactInnerIterations=self._solver[1],
            physicsClientId=c,
        )
        self.ground = pb.createMultiBody(
            0, pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c), physicsClientId=c
        )
        pb.changeDynamics(self.ground, -1, lateralFriction=self.friction, physicsClientId=c)
        self.robot = pb.loadURDF(
            str(_urdf_path(self.params)), [0, 0, 0.3],
            flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=c,
        )
        n = pb.getNumJoints(self.robot, physicsClientId=c)
        self.joint_index = {
            pb.getJointInfo(self.robot, i, physicsClientId=c)[1].decode(): i for i in range(n)
        }
        self.motors = [self.joint_index[name] for name in MOTOR_JOINTS]
        self.feet = [self.joint_index[f"{leg}_knee"] for leg in LEG_NAMES]  # lower links
        for foot in self.feet:
            pb.changeDynamics(self.robot, foot, lateralFriction=self.friction, physicsClientId=c)
        # free every joint: zero-force default motors (we apply torques ourselves)
        pb.setJointMotorControlArray(
            self.robot, list(range(n)), pb.VELOCITY_CONTROL, forces=[0.0] * n, physicsClientId=c
        )
        on_lower, on_coupler = coupler_points(self.params)
        leg = self.params.leg
        # constraint frames are relative to each link's centre of mass (mid-rod)
        lower_com = (on_lower[0], on_lower[1], on_lower[2] + leg.l2 / 2)
        coupler_com = (on_coupler[0], on_coupler[1], on_coupler[2] + leg.l5 / 2)
        for name in LEG_NAMES:
            cid = pb.createConstraint(
                self.robot, self.joint_index[f"{name}_knee"],
                self.robot, self.joint_index[f"{name}_coupler"],
                pb.JOINT_POINT2POINT, [0, 0, 0], lower_com, coupler_com, physicsClientId=c,
            )
            pb.changeConstraint(cid, maxForce=LOOP_MAX_FORCE, physicsClientId=c)
        ranges = joint_ranges(self.params)
        kinds = [name.split("_", 1)[1] for name in MOTOR_JOINTS]
        self._lo = np.array([ranges[k][0] for k in kinds])
        self._hi = np.array([ranges[k][1] for k in kinds])
        abd, sol = leg_ik_3d((0.0, 0.0, STANCE_U), self._kin, self.params)
        self._stand_pose = {"abd": abd, "motor1": sol.motor1, "motor2": sol.motor2,
                            "knee": sol.knee, "coupler": sol.coupler}
        self._stand_targets = np.array([abd, sol.motor1, sol.motor2] * len(LEG_NAMES))
        self.stand_height = -STANCE_U + self.params.foot_radius

    # -- Backend interface -----------------------------------------------------------------
    def reset(self) -> RobotState:
        """Standing pose, feet on the ground, zero velocity, t = 0."""
        c = self._cid
        pb.resetBasePositionAndOrientation(
            self.robot, [0, 0, self.stand_height + 0.002], [0, 0, 0, 1], physicsClientId=c
        )
        pb.resetBaseVelocity(self.robot, [0, 0, 0], [0, 0, 0], physicsClientId=c)
        for name in LEG_NAMES:
            for joint, value in self._stand_pose.items():
                pb.resetJointState(
                    self.robot, self.joint_index[f"{name}_{joint}"], value, 0.0, physicsClientId=c
                )
        self._targets = self._stand_targets.copy()
        self._t, self._energy, self._fell = 0.0, 0.0, False
        self._tau = np.zeros(len(self.motors))
        return self.read_state()

    def send_joint_targets(self, q: np.ndarray) -> None:
        """Set the 12 motor targets (rad); clipped to the joint limits."""
        q = np.asarray(q, dtype=float)
        if q.shape != (len(self.motors),):
            raise ValueError(f"need {len(self.motors)} joint targets, got shape {q.shape}")
        if not np.all(np.isfinite(q)):
            raise ValueError("joint targets must be finite")
        self._targets = np.clip(q, self._lo, self._hi)

    def step(self) -> RobotState:
        """Advance one control period (SUBSTEPS physics steps of PD torque control)."""
        c, robot, motors = self._cid, self.robot, self.motors
        kp, kd, lim, dt = self.kp, self.kd, self.torque_limit, self.physics_dt
        targets = self._targets.tolist()
        energy = 0.0
        tau = [0.0] * len(motors)
        # the first sub-step starts from the joint states read at the end of the last tick
        states = self._joint_states
        for sub in range(SUBSTEPS):
            if sub or states is None:
                states = pb.getJointStates(robot, motors, physicsClientId=c)
            for k, (q, qd, _, _) in enumerate(states):
                t = kp * (targets[k] - q) - kd * qd
                t = lim if t > lim else (-lim if t < -lim else t)
                tau[k] = t
                energy += abs(qd * t) * dt
            pb.setJointMotorControlArray(robot, motors, pb.TORQUE_CONTROL, forces=tau,
                                         physicsClientId=c)
            if self._profile:
                t0 = time.perf_counter()
                pb.stepSimulation(physicsClientId=c)
                self.physics_seconds += time.perf_counter() - t0
            else:
                pb.stepSimulation(physicsClientId=c)
        self._tau = np.array(tau)
        self._energy = energy
        self._t += self.control_dt
        return self.read_state()

    def read_state(self) -> RobotState:
        c, robot = self._cid, self.robot
        pos, quat = pb.getBasePositionAndOrientation(robot, physicsClientId=c)
        lin, ang = pb.getBaseVelocity(robot, physicsClientId=c)
        rpy = np.array(pb.getEulerFromQuaternion(quat))
        js = pb.getJointStates(robot, self.motors, physicsClientId=c)
        self._joint_states = js
        contacts = np.zeros(len(self.feet), dtype=bool)
        for cp in pb.getContactPoints(robot, self.ground, physicsClientId=c):
            link = cp[3]
            if link in self.feet:
                contacts[self.feet.index(link)] = True
        self._fell = self._fell or is_fallen(rpy, pos[2])
        return RobotState(
            t=self._t,
            base_pos=np.array(pos),
            base_quat=np.array(quat),
            base_rpy=rpy,
            base_lin_vel=np.array(lin),
            base_ang_vel=np.array(ang),
            joint_pos=np.array([s[0] for s in js]),
            joint_vel=np.array([s[1] for s in js]),
            joint_torque=self._tau.copy(),
            foot_contacts=contacts,
            energy=self._energy,
            fell=self._fell,
        )

    def close(self) -> None:
        if self._cid is not None and self._cid >= 0:
            try:
                pb.disconnect(physicsClientId=self._cid)
            except pb.error:
                pass
            self._cid = -1

    def __enter__(self) -> PybulletBackend:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass

