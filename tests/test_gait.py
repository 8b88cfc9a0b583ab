"""Trajectory library, command space and gait controller."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from quadteleop.gait import GaitController, TrajectoryLibrary, to_physical
from quadteleop.gait.commands import R_MIN, V_MAX, W_MAX
from quadteleop.gait.library import GRID_R, GRID_V, LibraryError


def test_command_mapping():
    c = to_physical(0.5, 0.0)
    assert c.speed_mps == pytest.approx(0.3) and c.yaw_rate == 0.0 and math.isinf(c.radius_m)
    full = to_physical(1.0, 1.0)
    assert full.speed_mps == pytest.approx(V_MAX)
    assert full.yaw_rate == pytest.approx(-W_MAX)  # right turn: clockwise, negative z-up
    assert full.radius_m == pytest.approx(R_MIN)
    assert to_physical(1.0, -1.0).yaw_rate == pytest.approx(W_MAX)
    stand = to_physical(0.0, 0.7)
    assert stand.speed_mps == 0.0 and stand.yaw_rate == 0.0
    for bad in ((1.5, 0.0), (0.0, float("nan")), (float("inf"), 0.0)):
        with pytest.raises(ValueError):
            to_physical(*bad)


def test_grid_has_100_cells_and_is_symmetric():
    lib = TrajectoryLibrary.unit()
    assert len(lib.cells) == 100
    assert np.allclose(GRID_V, -GRID_V[::-1]) and np.allclose(GRID_R, -GRID_R[::-1])
    assert lib.mirror_index(0) == 9


def test_interpolation_and_mirror():
    rng = np.random.default_rng(1)
    lib = TrajectoryLibrary(rng.uniform(0.5, 2.0, (10, 10, 4, 6)))
    assert np.allclose(lib.weights_at(*lib.cell_command(3, 4)), lib.weights[3, 4])
    mid = lib.weights_at((GRID_V[3] + GRID_V[4]) / 2, GRID_R[2])
    assert np.allclose(mid, np.sqrt(lib.weights[3, 2] * lib.weights[4, 2]))
    assert np.all(lib.weights_at(5.0, -5.0) == lib.weights[9, 0])
    m = lib.mirrored()
    # column j of the mirror = column 9-j of the original with left/right legs swapped
    assert np.allclose(m.weights[2, 7, 0], lib.weights[2, 2, 1])
    assert np.allclose(m.weights[2, 7, 3], lib.weights[2, 2, 2])
    assert np.allclose(m.mirrored().weights, lib.weights)


def test_library_roundtrip_and_bad_files(tmp_path):
    lib = TrajectoryLibrary.unit()
    path = lib.save(tmp_path / "lib.json")
    back = TrajectoryLibrary.load(path)
    assert np.array_equal(back.weights, lib.weights)
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(LibraryError, match="not valid JSON"):
        TrajectoryLibrary.load(tmp_path / "bad.json")
    data = json.loads(path.read_text())
    data["weights"][0][0][0][0] = -1.0
    (tmp_path / "neg.json").write_text(json.dumps(data))
    with pytest.raises(LibraryError, match="> 0"):
        TrajectoryLibrary.load(tmp_path / "neg.json")
    with pytest.raises(LibraryError, match="does not exist"):
        TrajectoryLibrary.load(tmp_path / "missing.json")


def test_controller_stands_then_trots_and_keeps_phase_on_command_change():
    ctl = GaitController("bezier")
    q0 = ctl.step(0.0, 0.0)
    assert np.allclose(q0, ctl.standing_targets) and not ctl.walking
    for _ in range(30):
        ctl.step(0.5, 0.0)
    phase = ctl.phase
    q_a = ctl._targets(0.5, 0.0)
    q_b = ctl.step(0.5, 1.0)  # abrupt change: new trajectory at once, same phase
    assert ctl.phase == pytest.approx((phase + ctl.frequency * 0.005) % 1.0)
    assert not np.allclose(q_a, q_b)
    # diagonal pairs mirror each other in the trot: fl and br swing together
    ctl2 = GaitController("bezier")
    ctl2.step(0.5, 0.0)
    feet = ctl2.foot_targets(0.5, 0.0)
    assert feet[0][2] == pytest.approx(feet[3][2]) and feet[1][2] == pytest.approx(feet[2][2])


def test_controller_returns_to_standing_after_zero_command():
    ctl = GaitController("elliptic")
    for _ in range(100):
        ctl.step(0.6, 0.2)
    for _ in range(round(2.0 / (ctl.frequency * 0.005))):
        q = ctl.step(0.0, 0.0)
    assert not ctl.walking
    assert np.allclose(q, ctl.standing_targets)


def test_controller_rejects_bad_command_without_changing_state():
    ctl = GaitController("bezier")
    ctl.step(0.5, 0.0)
    phase = ctl.phase
    with pytest.raises(ValueError):
        ctl.step(float("nan"), 0.0)
    with pytest.raises(ValueError):
        ctl.step(0.0, 2.0)
    assert ctl.phase == phase


def test_walk_cli_json():
    out = subprocess.run(
        [sys.executable, "-m", "quadteleop.cli", "walk", "--v", "0.3", "--r", "0.2",
         "--seconds", "2", "--gait", "elliptic", "--json"],
        capture_output=True, text=True, check=True,
    )
    data = json.loads(out.stdout.strip().splitlines()[-1])
    assert set(data["commanded"]) >= {"v", "r", "speed_mps", "yaw_rate"}
    assert set(data["measured"]) >= {
        "forward_speed", "lateral_speed", "yaw_rate", "roll_amplitude", "pitch_amplitude",
        "roll_rms", "pitch_rms", "energy",
    }
    assert isinstance(data["fell"], bool) and data["realtime_factor"] > 0
    assert data["measured"]["forward_speed"] > 0.05


def test_walk_cli_bad_input_is_a_clear_error():
    out = subprocess.run(
        [sys.executable, "-m", "quadteleop.cli", "walk", "--v", "3", "--json"],
        capture_output=True, text=True,
    )
    assert out.returncode == 2 and "outside the normalised range" in out.stderr
    out = subprocess.run(
        [sys.executable, "-m", "quadteleop.cli", "walk", "--v", "0.2", "--gait", "/nope.json"],
        capture_output=True, text=True,
    )
    assert out.returncode == 2 and "does not exist" in out.stderr


def test_tiny_speed_from_a_decaying_filter_still_stops_the_robot():
    ctl = GaitController("bezier")
    for _ in range(100):
        ctl.step(0.8, 0.3)
    v = 0.8
    for _ in range(600):  # exponential decay that never reaches exactly zero
        v *= 0.97
        q = ctl.step(v, 0.3)
    assert 0.0 < v < 1e-6
    assert not ctl.walking
    assert np.allclose(q, ctl.standing_targets)
