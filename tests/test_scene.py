"""The viser scene: served client, base pose read back from the scene's handle, bad states,
port release; the geometry against pybullet (link frames, passive five-bar angles); the swing
paths against the gait controller; the trail. One browser test (e2e): several viewers, cameras
that follow, nothing fetched from outside the host."""

from __future__ import annotations

import math
import socket
import time

import httpx
import numpy as np
import pybullet as pb
import pytest

from quadteleop.app.scene import SWING_SAMPLES, RobotScene, free_port
from quadteleop.app.scene_geometry import (
    BaseTrail,
    FiveBarPassive,
    UrdfModel,
    all_joint_angles,
    matrix_to_wxyz,
    stand_motor_angles,
    swing_segments,
    xyzw_to_matrix,
)
from quadteleop.gait.controller import TROT_OFFSETS, GaitController
from quadteleop.robot.params import DEFAULT_PARAMS, LEG_NAMES, hip_position
from quadteleop.robot.urdf import coupler_points, generate_urdf
from quadteleop.sim.backend import PybulletBackend


def _state(x: float, t: float, joints=None, v: float = 0.5) -> dict:
    return {"t": t, "base_pos": [x, 0.01, 0.25], "base_quat": [0.0, 0.0, 0.0, 1.0],
            "joints": list(stand_motor_angles() if joints is None else joints),
            "filtered": {"v": v, "r": 0.0}, "robot": {"x": x, "y": 0.01, "yaw": 0.0}}


def _wait_for(pred, timeout: float = 3.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.01)
    return pred()


@pytest.fixture
def scene():
    s = RobotScene(port=free_port(), rate_hz=60.0)
    s.start()
    yield s
    s.stop()


def test_serves_client_and_base_follows_pushed_states(scene):
    r = httpx.get(scene.url, timeout=10.0)
    assert r.status_code == 200
    assert "<html" in r.text.lower() and "viser" in r.text.lower()
    for k, x in enumerate(np.linspace(0.0, 0.5, 6)):
        scene.push(_state(float(x), 0.1 * k))
        assert _wait_for(lambda x=x: abs(scene.base_position()[0] - x) < 1e-9), (
            f"base at {scene.base_position()}, pushed x={x}")
    assert scene.base_position()[1] == pytest.approx(0.01)
    # the base handle is set before the update's end (trail, swing paths, cameras)
    assert _wait_for(lambda: scene.stats["updates"] >= 5)
    st = scene.stats
    assert st["errors"] == 0 and st["p99_ms"] is not None


def test_bad_states_never_kill_the_scene_thread(scene):
    scene.push(_state(0.2, 0.0))
    assert _wait_for(lambda: abs(scene.base_position()[0] - 0.2) < 1e-9)
    nan = float("nan")
    bad = [
        "not a dict", None, {}, {"t": nan},
        {"t": 0.1, "base_pos": [nan, 0, 0], "base_quat": [0, 0, 0, 0]},
        {"t": 0.2, "base_pos": [1, 2], "joints": [0.0] * 5, "filtered": {"v": "fast"}},
        {"t": 0.3, "joints": [nan] * 12, "filtered": {"v": nan, "r": math.inf}},
        {"t": "soon", "base_pos": "here", "base_quat": None, "filtered": []},
        {"t": 0.4, "joints": [1e6] * 12},  # a five-bar that cannot close: still drawn
    ]
    for s in bad:
        scene.push(s)
        if s is not None:  # None is "nothing pushed yet" to the thread; it is skipped
            # the thread took this state, and its update (under the scene's lock) is over
            assert _wait_for(lambda s=s: scene._posed is s)
            with scene._lock:
                pass
    # the missing or non-finite positions kept the last good one
    assert scene.base_position()[0] == pytest.approx(0.2)
    scene.push(_state(0.35, 0.5))
    assert _wait_for(lambda: abs(scene.base_position()[0] - 0.35) < 1e-9)
    assert scene._thread.is_alive()
    assert scene.stats["errors"] == 1  # the one non-dict state was counted, not fatal
    assert np.all(np.isfinite(scene._shapes[1].batched_positions))


def test_stop_frees_the_port_and_busy_port_is_an_error():
    port = free_port()
    s = RobotScene(port=port)
    s.start()
    with pytest.raises(OSError, match="in use"):
        RobotScene(port=port).start()
    s.stop()
    assert s._thread is None
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", port))  # raises if the port were still held
    with pytest.raises(RuntimeError):
        s.base_position()


def test_link_frames_match_pybullet():
    """Our forward kinematics of the generated URDF, given pybullet's 20 joint angles,
    puts every link frame where pybullet has it."""
    model = UrdfModel.from_urdf(generate_urdf())
    assert len(model.joints) == 20 and len(model.links) == 21
    sim = PybulletBackend()
    try:
        sim.reset()
        ctl = GaitController("learned")
        for _ in range(60):
            sim.send_joint_targets(ctl.step(0.5, 0.3))
            sim.step()
        c, robot = sim._cid, sim.robot
        q = model.joint_vector({name: pb.getJointState(robot, i, physicsClientId=c)[0]
                                for name, i in sim.joint_index.items()})
        T = model.link_poses(q)
        pos, quat = pb.getBasePositionAndOrientation(robot, physicsClientId=c)
        base = np.eye(4)
        base[:3, :3], base[:3, 3] = xyzw_to_matrix(np.array(quat)), pos
        for name, i in sim.joint_index.items():
            child = pb.getJointInfo(robot, i, physicsClientId=c)[12].decode()
            ls = pb.getLinkState(robot, i, computeForwardKinematics=1, physicsClientId=c)
            world = base @ T[model.links.index(child)]
            np.testing.assert_allclose(world[:3, 3], ls[4], atol=1e-6, err_msg=name)
            np.testing.assert_allclose(world[:3, :3], xyzw_to_matrix(np.array(ls[5])),
                                       atol=1e-6, err_msg=name)
    finally:
        sim.close()


def test_passive_angles_match_pybullet_while_walking():
    """The knee and coupler angles computed from the 12 motors agree with pybullet's over
    1 s of a v = 0.5 trot. pybullet closes each five-bar with a soft constraint that opens
    by up to ~0.6 mm on a 40 mm lever, so agreement is to about ten mrad at worst."""
    sim = PybulletBackend()
    passive = FiveBarPassive()
    try:
        sim.reset()
        ctl = GaitController("learned")
        errors = []
        for _ in range(200):
            sim.send_joint_targets(ctl.step(0.5, 0.0))
            st = sim.step()
            ours = all_joint_angles(st.joint_pos, passive)
            for leg in LEG_NAMES:
                for j in ("knee", "coupler"):
                    theirs = pb.getJointState(sim.robot, sim.joint_index[f"{leg}_{j}"],
                                              physicsClientId=sim._cid)[0]
                    errors.append(abs(theirs - ours[f"{leg}_{j}"]))
        assert st.base_pos[0] > 0.1  # it walked
        errors = np.array(errors)
        assert errors.mean() < 3e-3, errors.mean()
        assert errors.max() < 20e-3, errors.max()
    finally:
        sim.close()


def test_passive_angles_close_the_loop_exactly():
    """Posed with our passive angles, the coupler's tip meets the lower link's coupler
    point (the five-bar closes), across the foot work-space."""
    model = UrdfModel.from_urdf(generate_urdf())
    passive = FiveBarPassive()
    on_lower, on_coupler = coupler_points()
    ctl = GaitController("learned")
    for k in range(40):
        motors = ctl.step(0.8, -0.4)
        if k % 5:
            continue
        T = model.link_poses(model.joint_vector(all_joint_angles(motors, passive)))
        for leg in LEG_NAMES:
            lower = T[model.links.index(f"{leg}_lower")]
            coupler = T[model.links.index(f"{leg}_coupler")]
            a = lower[:3, :3] @ on_lower + lower[:3, 3]
            b = coupler[:3, :3] @ on_coupler + coupler[:3, 3]
            assert np.linalg.norm(a - b) < 1e-9


def test_swing_paths_are_the_controllers_feet():
    """Points of the drawn swing are where the controller puts each foot at that phase."""
    ctl = GaitController("learned")
    v, r = 0.6, 0.3
    seg = swing_segments(ctl, v, r, SWING_SAMPLES + 1)
    assert seg.shape == (4 * SWING_SAMPLES, 2, 3)
    ctl.walking = True
    for i in (0, 6, 12, 24):  # phases 0, 0.125, 0.25, 0.5 of each leg's own cycle
        ph = 0.5 * i / SWING_SAMPLES
        for k, leg in enumerate(LEG_NAMES):
            ctl.phase = (ph - TROT_OFFSETS[leg]) % 1.0
            foot = np.array(ctl.foot_targets(v, r)[k]) + hip_position(DEFAULT_PARAMS, leg)
            rows = seg[k * SWING_SAMPLES:(k + 1) * SWING_SAMPLES]
            drawn = rows[i, 0] if i < SWING_SAMPLES else rows[-1, 1]
            np.testing.assert_allclose(drawn, foot, atol=1e-6)
    # the swing lifts the foot above the stance line
    assert seg[:, :, 2].max() > seg[:, :, 2].min() + 0.05


def test_trail_keeps_ten_seconds_and_resets():
    trail = BaseTrail()
    redraws = 0
    for k in range(750):  # 15 s at 50 Hz, walking along x at 0.3 m/s
        t = 0.02 * k
        redraws += trail.add(t, np.array([0.3 * t, 0.0, 0.25]))
    assert 9.9 <= trail.span() <= 10.0
    assert 70 <= redraws <= 80  # about every 0.2 s
    seg = trail.segments()
    assert seg.shape == (trail.points - 1, 2, 3)
    assert seg[-1, 1, 0] == pytest.approx(0.3 * 14.98, abs=1e-4)
    assert seg[0, 0, 0] == pytest.approx(0.3 * 4.98, abs=0.02)
    assert np.all(seg[:, :, 2] == pytest.approx(trail.height))
    assert trail.add(0.0, np.zeros(3))  # time went back (a reset): redraw at once
    assert trail.segments() is None


def test_quaternions_from_matrices():
    rng = np.random.default_rng(3)
    q = rng.normal(size=(200, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    R = np.array([xyzw_to_matrix(np.array([x, y, z, w])) for w, x, y, z in q])
    back = matrix_to_wxyz(R)
    np.testing.assert_allclose(np.abs(np.sum(back * q, axis=1)), 1.0, atol=1e-9)


@pytest.mark.e2e
def test_browsers_watch_with_following_cameras_and_no_outside_requests():
    """Two headless Chromium pages watch at once; each camera looks at the robot as it
    walks; every request the pages make goes to the scene's own host and port."""
    from playwright.sync_api import sync_playwright

    scene = RobotScene(port=free_port(), rate_hz=30.0)
    scene.start()
    requests: list[str] = []
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=[
                "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                "--disable-component-update", "--no-first-run"])
            try:
                for _ in range(2):
                    page = browser.new_page(viewport={"width": 480, "height": 320})
                    page.on("request", lambda req: requests.append(req.url))
                    page.goto(scene.url)
                assert _wait_for(lambda: scene.stats["clients"] == 2, timeout=60.0)
                for k in range(40):
                    scene.push(_state(0.02 * k, 0.05 * k))
                    time.sleep(0.04)
                target = scene.base_position()
                for client in scene.server.get_clients().values():
                    assert _wait_for(lambda c=client: np.allclose(
                        c.camera.look_at[:2], target[:2], atol=0.02), timeout=10.0), (
                        client.camera.look_at, target)
                    dist = np.linalg.norm(client.camera.position - client.camera.look_at)
                    assert 0.5 < dist < 2.5  # near enough that the robot is not a speck
            finally:
                browser.close()
    finally:
        scene.stop()
    hosts = {u.split("/")[2] for u in requests if "://" in u}
    assert requests and hosts == {f"127.0.0.1:{scene.port}"}, hosts


def test_unit_meshes_are_closed_and_face_outwards():
    """Each primitive's faces point away from its centre (front faces render), and the
    divergence-theorem volume is the shape's (cube 1, cylinder ≈ π, sphere ≈ 4π/3)."""
    from quadteleop.app.scene_meshes import UNIT_MESHES

    want = {"box": 1.0, "cylinder": math.pi, "sphere": 4.0 * math.pi / 3.0}
    for kind, make in UNIT_MESHES.items():
        v, f = make()
        a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        normals = np.cross(b - a, c - a)
        assert np.all(np.einsum("ij,ij->i", normals, (a + b + c) / 3.0) > 0), kind
        volume = np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0
        assert volume == pytest.approx(want[kind], rel=0.1), kind
