"""Rational Bézier curves, swing/stance paths and the paper's turning formulas."""

import math

import numpy as np
import pytest

from quadteleop.gait.bezier import rational_bezier, rational_bezier_2d, rational_bezier_bernstein
from quadteleop.gait.planes import leg_planes, paper_phi, paper_step_length
from quadteleop.gait.trajectory import (
    MAX_STEP,
    STANCE_U,
    bezier_foot,
    elliptic_foot,
    sample_swing,
    swing_control_points,
)
from quadteleop.robot import Workspace


def test_de_casteljau_equals_bernstein():
    rng = np.random.default_rng(3)
    for _ in range(200):
        n = rng.integers(1, 9)
        pts = rng.normal(size=(n + 1, 2))
        w = rng.uniform(0.05, 5.0, size=n + 1)
        for t in (0.0, 1.0, *rng.uniform(0, 1, 5)):
            a = rational_bezier(pts, w, float(t))
            b = rational_bezier_bernstein(pts, w, float(t))
            assert np.max(np.abs(a - b)) < 1e-12
            c = rational_bezier_2d(tuple(pts[:, 0]), tuple(pts[:, 1]), tuple(w), float(t))
            assert np.max(np.abs(np.array(c) - b)) < 1e-12


def test_weights_must_be_positive():
    pts = np.zeros((3, 2))
    with pytest.raises(ValueError, match="> 0"):
        rational_bezier(pts, np.array([1.0, 0.0, 1.0]), 0.5)
    with pytest.raises(ValueError, match="outside"):
        rational_bezier(pts, np.ones(3), 1.5)


def test_swing_curve_inside_trapezoid():
    ws = Workspace()
    rng = np.random.default_rng(0)
    for sl in (0.0, 0.05, -0.08, 0.15, MAX_STEP, -MAX_STEP):
        for _ in range(20):
            w = tuple(rng.uniform(0.1, 10.0, 6))
            for x, u in sample_swing(sl, w, 100):
                assert ws.contains(x, u, tol=1e-12), (sl, w, x, u)
        xs, us = swing_control_points(sl)
        assert all(ws.contains(x, u) for x, u in zip(xs, us))


def test_swing_and_stance_meet_at_end_points():
    sl, w = 0.1, (1.0, 2.0, 0.5, 1.5, 1.0, 3.0)
    start = bezier_foot(0.0, sl, w)
    assert start == pytest.approx((-0.05, STANCE_U))
    end_swing = bezier_foot(0.4999999, sl, w)
    assert end_swing == pytest.approx((0.05, STANCE_U), abs=1e-5)
    assert bezier_foot(0.5, sl, w) == pytest.approx((0.05, STANCE_U))
    assert bezier_foot(0.75, sl, w) == pytest.approx((0.0, STANCE_U))
    # backwards: mirrored
    assert bezier_foot(0.0, -sl, w) == pytest.approx((0.05, STANCE_U))
    e = elliptic_foot(0.25, sl)
    assert e[0] == pytest.approx(0.0, abs=1e-12) and e[1] > STANCE_U + 0.05


L, W = 0.24, 0.12


@pytest.mark.parametrize("r", [0.3, 0.5, 1.0, -0.3, -2.0])
def test_phi_and_step_length_hand_computed(r):
    for delta in (1, -1):
        hand_phi = math.atan((L / 2) / (abs(r) + delta * math.copysign(1, r) * W / 2))
        assert paper_phi(r, delta) == pytest.approx(hand_phi, abs=1e-12)
        hand_sl = 0.1 * (abs(r) + delta * math.copysign(1, r) * W / 2) / abs(r)
        assert paper_step_length(0.1, r, delta) == pytest.approx(hand_sl, abs=1e-12)


def test_specific_numbers():
    # r = 0.5 m right turn, left leg: atan(0.12 / 0.56), sl = v * 0.56 / 0.5
    assert paper_phi(0.5, 1) == pytest.approx(0.21109, abs=1e-5)
    assert paper_step_length(0.2, 0.5, 1) == pytest.approx(0.224)
    assert paper_step_length(0.2, 0.5, -1) == pytest.approx(0.176)


def test_straight_and_standing_limits():
    for delta in (1, -1):
        assert paper_phi(math.inf, delta) == 0.0
        assert paper_step_length(0.1, math.inf, delta) == pytest.approx(0.1)
        assert paper_step_length(0.0, 0.4, delta) == 0.0
    planes = leg_planes(0.0, 0.0)
    assert all(p == (0.0, 0.0) for p in planes.values())
    planes = leg_planes(0.1, 0.0)
    assert all(p[0] == 0.0 and p[1] == pytest.approx(0.1) for p in planes.values())


def test_leg_planes_signs_for_right_turn():
    kappa = 1 / 0.5
    planes = leg_planes(0.1, kappa)
    # right turn: left legs on the outside take longer steps
    assert planes["fl"][1] > planes["fr"][1]
    assert planes["bl"][1] > planes["br"][1]
    # front feet step towards the right (negative angle), back feet towards the left
    assert planes["fl"][0] < 0 and planes["fr"][0] < 0
    assert planes["bl"][0] > 0 and planes["br"][0] > 0
    assert abs(planes["fl"][0]) == pytest.approx(paper_phi(0.5, 1))
    assert planes["fl"][1] == pytest.approx(paper_step_length(0.1, 0.5, 1))
