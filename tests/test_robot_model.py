"""The generated URDF: mass, joints, limits, and that pybullet and yourdfpy both load it."""

import pybullet as pb
import pytest
import yourdfpy

from quadteleop.robot.params import DEFAULT_PARAMS
from quadteleop.robot.urdf import MOTOR_JOINTS, PASSIVE_JOINTS, generate_urdf, write_urdf


@pytest.fixture(scope="module")
def urdf_path(tmp_path_factory):
    return write_urdf(tmp_path_factory.mktemp("urdf") / "stoch2.urdf")


def test_no_meshes_and_one_source():
    text = generate_urdf()
    assert "<mesh" not in text
    assert text == generate_urdf(DEFAULT_PARAMS)


def test_loads_in_yourdfpy(urdf_path):
    robot = yourdfpy.URDF.load(str(urdf_path))
    names = set(robot.actuated_joint_names)
    assert set(MOTOR_JOINTS) <= names and set(PASSIVE_JOINTS) <= names
    total = sum(link.inertial.mass for link in robot.robot.links if link.inertial)
    assert total == pytest.approx(5.2, abs=0.1)
    for name in MOTOR_JOINTS:
        j = robot.joint_map[name]
        assert j.limit.lower < j.limit.upper
        assert j.limit.effort == pytest.approx(DEFAULT_PARAMS.torque_limit)


def test_loads_in_pybullet_with_sane_inertias(urdf_path):
    cid = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(urdf_path), flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)
        n = pb.getNumJoints(body, physicsClientId=cid)
        assert n == len(MOTOR_JOINTS) + len(PASSIVE_JOINTS)
        total = 0.0
        for link in range(-1, n):
            info = pb.getDynamicsInfo(body, link, physicsClientId=cid)
            mass, inertia = info[0], info[2]
            total += mass
            assert mass > 0
            ixx, iyy, izz = inertia
            assert min(inertia) > 0
            assert ixx + iyy >= izz - 1e-12 and iyy + izz >= ixx - 1e-12 and ixx + izz >= iyy - 1e-12
        assert total == pytest.approx(5.2, abs=0.1)
        # collision primitives on the chassis and the feet
        shapes = pb.getCollisionShapeData(body, -1, physicsClientId=cid)
        assert shapes and shapes[0][2] == pb.GEOM_BOX
    finally:
        pb.disconnect(physicsClientId=cid)
