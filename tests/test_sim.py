"""The pybullet backend: loop closure, standing, walking, turning, bad input."""

import math

import numpy as np
import pybullet as pb
import pytest

from quadteleop.bridge import Backend
from quadteleop.gait.commands import to_physical
from quadteleop.sim import PHYSICS_DT, PybulletBackend
from quadteleop.sim.walk import run_walk


@pytest.fixture(scope="module")
def sim():
    backend = PybulletBackend()
    yield backend
    backend.close()


def test_backend_interface_and_physics_step(sim):
    assert isinstance(sim, Backend)
    assert PHYSICS_DT <= 0.002
    assert sim.control_dt == pytest.approx(0.005)


def test_loop_closure_holds(sim):
    state = sim.reset()
    for _ in range(100):
        sim.send_joint_targets(state.joint_pos)
        sim.step()
    c = sim._cid
    from quadteleop.robot.urdf import coupler_points

    on_lower, on_coupler = coupler_points()
    for leg in ("fl", "fr", "bl", "br"):
        lo = pb.getLinkState(sim.robot, sim.joint_index[f"{leg}_knee"],
                             computeForwardKinematics=1, physicsClientId=c)
        co = pb.getLinkState(sim.robot, sim.joint_index[f"{leg}_coupler"],
                             computeForwardKinematics=1, physicsClientId=c)
        a = pb.multiplyTransforms(lo[4], lo[5], on_lower, [0, 0, 0, 1])[0]
        b = pb.multiplyTransforms(co[4], co[5], on_coupler, [0, 0, 0, 1])[0]
        assert np.linalg.norm(np.subtract(a, b)) < 1e-3


def test_loop_closure_holds_while_walking_fast_and_turning(sim):
    from quadteleop.gait.controller import GaitController
    from quadteleop.robot.urdf import coupler_points

    sim.reset()
    ctl = GaitController("learned")
    on_lower, on_coupler = coupler_points()
    worst = 0.0
    for _ in range(400):  # 2 s at full speed in the tightest turn
        sim.send_joint_targets(ctl.step(1.0, 1.0))
        sim.step()
        for leg in ("fl", "fr", "bl", "br"):
            lo = pb.getLinkState(sim.robot, sim.joint_index[f"{leg}_knee"],
                                 computeForwardKinematics=1, physicsClientId=sim._cid)
            co = pb.getLinkState(sim.robot, sim.joint_index[f"{leg}_coupler"],
                                 computeForwardKinematics=1, physicsClientId=sim._cid)
            a = pb.multiplyTransforms(lo[4], lo[5], on_lower, [0, 0, 0, 1])[0]
            b = pb.multiplyTransforms(co[4], co[5], on_coupler, [0, 0, 0, 1])[0]
            worst = max(worst, float(np.linalg.norm(np.subtract(a, b))))
    assert worst < 2e-3


def test_cached_first_substep_state_changes_nothing():
    # step() starts its first PD sub-step from the states read_state cached; the result must
    # be bit-identical to reading them afresh
    from quadteleop.gait.controller import GaitController

    traces = []
    for fresh in (False, True):
        with PybulletBackend() as b:
            b.reset()
            ctl = GaitController("bezier")
            for _ in range(60):
                b.send_joint_targets(ctl.step(0.8, 0.3))
                if fresh:
                    b._joint_states = None
                state = b.step()
            traces.append(np.concatenate([state.base_pos, state.joint_pos, state.joint_torque]))
    assert np.array_equal(traces[0], traces[1])


def test_solver_settings_validated():
    with pytest.raises(ValueError, match="at least 1"):
        PybulletBackend(solver_iterations=0)


def test_bad_targets_rejected(sim):
    sim.reset()
    with pytest.raises(ValueError, match="12"):
        sim.send_joint_targets(np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        sim.send_joint_targets(np.full(12, np.nan))


def test_stands_ten_seconds_on_zero_command(sim):
    out = run_walk(0.0, 0.0, 10.0, "bezier", backend=sim)
    assert not out["fell"]
    m = out["measured"]
    assert m["distance"] < 0.05
    assert m["roll_amplitude"] < 0.02 and m["pitch_amplitude"] < 0.02


def test_state_fields(sim):
    s = sim.reset()
    s = sim.step()
    assert s.joint_pos.shape == s.joint_vel.shape == s.joint_torque.shape == (12,)
    assert s.foot_contacts.all()
    assert s.energy >= 0 and not s.fell
    assert s.base_pos[2] > 0.2


@pytest.mark.parametrize("gait", ["learned", "bezier", "elliptic"])
@pytest.mark.parametrize("v", [0.5, -0.5])
def test_walks_straight_at_commanded_speed(sim, gait, v):
    out = run_walk(v, 0.0, 5.0, gait, backend=sim)
    m = out["measured"]
    want = to_physical(v, 0.0).speed_mps
    assert not out["fell"]
    assert m["forward_speed"] == pytest.approx(want, rel=0.25)
    assert math.copysign(1, m["displacement_forward"]) == math.copysign(1, v)
    assert m["lateral_drift"] < 0.15


@pytest.mark.parametrize("gait", ["learned", "bezier", "elliptic"])
@pytest.mark.parametrize("r", [0.5, -0.5])
def test_turns_with_commanded_yaw_rate(sim, gait, r):
    out = run_walk(0.5, r, 5.0, gait, backend=sim)
    want = to_physical(0.5, r).yaw_rate
    m = out["measured"]
    assert not out["fell"]
    # right turn (r > 0) is clockwise from above: negative z-up yaw rate
    assert math.copysign(1, m["yaw_rate"]) == -math.copysign(1, r)
    assert m["yaw_rate"] == pytest.approx(want, rel=0.35)


def test_fall_is_detected(sim):
    sim.reset()
    c = sim._cid
    pb.resetBasePositionAndOrientation(sim.robot, [0, 0, 0.3],
                                       pb.getQuaternionFromEuler([1.2, 0, 0]), physicsClientId=c)
    assert sim.read_state().fell
    state = sim.reset()
    assert not state.fell
