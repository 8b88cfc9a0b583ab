"""The Ray path: the same one-cell run on a local Ray instance gives a cell of the same quality."""

from __future__ import annotations

import numpy as np
import pytest

from quadteleop.gaitlearn.ars import ARSConfig
from quadteleop.gaitlearn.learn import LearnConfig, LocalPool, RayPool, learn_library
from quadteleop.gaitlearn.objective import RolloutSpec

ray = pytest.importorskip("ray")

SPEC = RolloutSpec(stand_seconds=0.3, walk_seconds=1.4, skip_seconds=0.8)
CFG = LearnConfig(
    iterations=2,
    seed_factor=1,
    spec=SPEC,
    ars=ARSConfig(n_directions=2, top_b=1, step=0.15, noise=0.2),
)


def test_ray_cell_matches_local(tmp_path):
    local = LocalPool(2)
    try:
        a = learn_library(tmp_path / "local.json", [(7, 5)], CFG, pool=local)["cells"]["7,5"]
    finally:
        local.close()
    pool = RayPool(2)  # starts a local Ray instance
    try:
        assert pool.name.startswith("ray")
        b = learn_library(tmp_path / "ray.json", [(7, 5)], CFG, pool=pool)["cells"]["7,5"]
    finally:
        pool.close()
    assert b["status"] == "done" and b["rollouts"] == a["rollouts"]
    assert b["j_best"] < b["j_start"]
    # same seeds, same simulator: the same cell, up to the simulator's run-to-run noise
    assert b["j_best"] == pytest.approx(a["j_best"], rel=0.05)
    assert b["learned"]["j"] == pytest.approx(a["learned"]["j"], rel=0.05)
    assert np.allclose(b["theta"], a["theta"], atol=0.05)
