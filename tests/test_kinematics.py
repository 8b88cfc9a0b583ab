"""Five-bar kinematics, 3-D IK with abduction, and the work-space."""

import math

import numpy as np
import pytest

from quadteleop.robot import (
    DEFAULT_PARAMS,
    LEG_NAMES,
    FiveBarKinematics,
    UnreachableError,
    Workspace,
    leg_fk_3d,
    leg_ik_3d,
)
from quadteleop.robot.params import hip_position


def test_fk_ik_roundtrip_dense_workspace_grid_every_leg():
    kin, ws = FiveBarKinematics(), Workspace()
    grid = ws.grid(41)
    assert len(grid) == 41 * 41
    for leg in LEG_NAMES:
        # each leg has its own hip; the planar problem is the same, abduction exercised too
        hip = np.array(hip_position(DEFAULT_PARAMS, leg))
        for x, u in grid:
            sol = kin.ik(x, u)
            fx, fu = kin.fk(sol.motor1, sol.motor2)
            assert abs(fx - x) < 1e-6 and abs(fu - u) < 1e-6
        for x, u in grid[::7]:
            for y in (-0.03, 0.0, 0.03):
                foot = (x, y, u)
                abd, sol = leg_ik_3d(foot)
                back = np.array(leg_fk_3d(abd, sol.motor1, sol.motor2)) + hip
                assert np.allclose(back - hip, foot, atol=1e-6)


@pytest.mark.parametrize(
    "point",
    [(0.0, -0.40), (0.30, -0.20), (0.0, -0.02), (float("nan"), -0.2)],
)
def test_unreachable_point_gives_clear_error(point):
    with pytest.raises(UnreachableError, match=r"reach|finite|close"):
        FiveBarKinematics().ik(*point)


def test_unreachable_3d_targets():
    with pytest.raises(UnreachableError, match="abduction"):
        leg_ik_3d((0.0, 0.2, -0.2))
    with pytest.raises(UnreachableError, match="below the hip"):
        leg_ik_3d((0.0, 0.0, 0.1))


def test_ik_is_a_valueerror_subclass():
    assert issubclass(UnreachableError, ValueError)


def test_workspace_trapezoid():
    ws = Workspace()
    assert math.isclose(ws.half_width(-0.145), 0.067, abs_tol=1e-3)
    assert math.isclose(ws.half_width(-0.245), 0.1177, abs_tol=1e-3)
    assert ws.contains(0.0, -0.2)
    assert ws.contains(0.117, -0.245)
    assert not ws.contains(0.0, -0.25)
    assert not ws.contains(0.0, -0.14)
    assert not ws.contains(0.09, -0.15)


def test_abduction_moves_foot_sideways():
    abd, sol = leg_ik_3d((0.0, 0.02, -0.22))
    assert abd > 0
    x, y, z = leg_fk_3d(abd, sol.motor1, sol.motor2)
    assert y == pytest.approx(0.02, abs=1e-9) and z == pytest.approx(-0.22, abs=1e-9)
