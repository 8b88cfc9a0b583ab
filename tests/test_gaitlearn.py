"""Gait learning: ARS, the objective, mirror symmetry, resume after a kill, atomic files."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from quadteleop.gait.controller import UNIT_LIBRARY, GaitController
from quadteleop.gait.library import GRID_R, GRID_V, MIRROR_LEGS, LibraryError, TrajectoryLibrary
from quadteleop.gaitlearn.ars import ARS, ARSConfig
from quadteleop.gaitlearn.learn import (
    LearnConfig,
    LocalPool,
    build_library,
    cell_order,
    checkpoint_path,
    learn_library,
    learned_cells,
    load_checkpoint,
    mirror_weights,
    parse_cells,
    theta_from_weights,
    weights_from_theta,
)
from quadteleop.gaitlearn.objective import (
    TILT_SPEC,
    RolloutSpec,
    cell_library,
    cost_against,
    counted_steps,
    rollout,
)
from quadteleop.sim.walk import WalkTrace, run_walk

#: short rollouts for tests: 0.3 s stand, 1.4 s walk, the last 0.6 s counted
FAST_SPEC = RolloutSpec(stand_seconds=0.3, walk_seconds=1.4, skip_seconds=0.8)
FAST_ARS = ARSConfig(n_directions=2, top_b=1, step=0.15, noise=0.2)
CELL = (7, 5)  # v̂ = 0.556, r̂ = 0.111


def test_ars_minimises_a_quadratic():
    target = np.linspace(-1, 1, 8)

    def cost(points):
        return [float(np.sum((p - target) ** 2)) for p in points]

    opt = ARS(
        ARSConfig(n_directions=4, top_b=2, step=0.1, noise=0.1), np.zeros(8), cost([np.zeros(8)])[0]
    )
    for it in range(150):
        opt.step(cost, np.random.default_rng(it))
    assert cost([opt.theta])[0] < 0.1 * cost([np.zeros(8)])[0]
    assert opt.best_j <= opt.j0
    again = ARS.from_dict(json.loads(json.dumps(opt.to_dict())))
    assert np.allclose(again.theta, opt.theta) and again.iteration == 150


def test_parameterisation_is_positive_and_invertible():
    rng = np.random.default_rng(1)
    for n in (16, 20):
        th = rng.normal(0, 2, n)
        w = weights_from_theta(th)
        assert w.shape == (4, 6) and np.all(w > 0) and np.allclose(w[:, 0], 1)
    th = rng.normal(0, 1, 20)
    assert np.allclose(theta_from_weights(weights_from_theta(th)), th)
    with pytest.raises(ValueError):
        weights_from_theta(np.zeros(7))


def test_grid_cells_order_and_parse():
    cells = learned_cells()
    assert len(cells) == 50 and all(GRID_R[j] > 0 for _, j in cells)
    order = cell_order(cells)
    assert sorted(order) == sorted(cells)
    assert order[0] == CELL
    assert parse_cells("0.556:0.111,0.556:-0.111") == [CELL]


def test_short_run_lowers_J_below_the_start(tmp_path):
    out = tmp_path / "lib.json"
    cfg = LearnConfig(iterations=2, seed_factor=1, spec=FAST_SPEC, ars=FAST_ARS)
    pool = LocalPool(2)
    try:
        state = learn_library(out, [CELL], cfg, pool=pool)
    finally:
        pool.close()
    rec = state["cells"]["7,5"]
    assert rec["status"] == "done"
    assert rec["j_best"] < rec["j_start"]
    # independent rollouts of the learned and the starting (unit) weights confirm it
    meta = TrajectoryLibrary.load(UNIT_LIBRARY).meta
    ell = rollout(None, 0.556, 0.111, FAST_SPEC, meta)
    j_learned = rollout(np.asarray(rec["weights"]), 0.556, 0.111, FAST_SPEC, meta, ref=ell)["j"]
    j_unit = rollout(np.ones((4, 6)), 0.556, 0.111, FAST_SPEC, meta, ref=ell)["j"]
    # (a worker reuses its backend; a fresh one agrees to ~1e-4)
    assert j_learned == pytest.approx(rec["j_best"], rel=1e-3)
    assert rec["warm_start"] == "unit"
    # the mirror check walked the best points at −r̂ and shipped the one with the best worse side
    m = rec["mirror"]
    assert len(m["j_mirror"]) == len(m["j"]) >= 1 and not any(m["mirror_fell"])
    assert rec["j_best"] == pytest.approx(m["j"][m["chosen"]])
    assert max(m["j"][m["chosen"]], m["j_mirror"][m["chosen"]]) == min(map(max, m["j"], m["j_mirror"]))
    assert j_learned < j_unit
    lib = TrajectoryLibrary.load(out)
    assert np.allclose(lib.weights[7, 5], rec["weights"])
    assert np.allclose(lib.weights[7, 4], np.asarray(rec["weights"])[list(MIRROR_LEGS)])
    unit = TrajectoryLibrary.load(UNIT_LIBRARY)
    assert lib.stride_gain == unit.stride_gain and lib.turn_gain == unit.turn_gain
    assert np.allclose(lib.weights[0, 0], unit.weights[0, 0])  # untouched cell
    # refining a learned library (--base): the cell's own weights there are a start candidate
    cfg1 = LearnConfig(iterations=1, seed_factor=1, spec=FAST_SPEC, ars=FAST_ARS)
    pool = LocalPool(2)
    try:
        again = learn_library(tmp_path / "refined.json", [CELL], cfg1, pool=pool, base=out)
    finally:
        pool.close()
    rec2 = again["cells"]["7,5"]
    assert rec2["warm_start"] == "base"
    assert rec2["j_start"] == pytest.approx(rec["j_best"], rel=1e-3)
    assert rec2["j_best"] <= rec2["j_start"]


def test_relative_cost_measures_against_the_elliptic():
    spec = RolloutSpec()
    t = counted_steps(spec)
    assert t == 500
    ell = {"fell": False, "energy": 40.0, "roll_amplitude": 0.01, "pitch_amplitude": 0.02,
           "speed_error": 0.05, "j": float("nan")}
    base = spec.energy_weight + spec.roll_weight_rel + spec.pitch_weight_rel
    # the elliptic against itself: the sum of the weights per counted step, no guard
    assert cost_against(ell, ell, spec) == pytest.approx(base * t)
    half = {**ell, "roll_amplitude": 0.005, "pitch_amplitude": 0.01}
    rocking = spec.roll_weight_rel + spec.pitch_weight_rel
    assert cost_against(half, ell, spec) == pytest.approx((base - rocking / 2) * t)
    slow = {**ell, "speed_error": 0.18}  # 3 % past the 15 % margin, inside the wall
    assert cost_against(slow, ell, spec) == pytest.approx(
        base * t + spec.speed_penalty * t * 0.03
    )
    stalled = {**ell, "speed_error": 0.25}  # 10 % past the margin, 5 % past the 20 % wall
    assert spec.wall_penalty == 0.0  # the wall is off by default
    assert cost_against(stalled, ell, spec) == pytest.approx(base * t + spec.speed_penalty * t * 0.10)
    walled = RolloutSpec(wall_penalty=100.0)
    assert cost_against(stalled, ell, walled) == pytest.approx(
        base * t + walled.speed_penalty * t * 0.10 + 100.0 * t * 0.05
    )
    assert cost_against(slow, ell, walled) == cost_against(slow, ell, spec)  # inside the wall
    # two points past the wall cost as much as all the rocking a shape could remove
    assert walled.wall_penalty * 0.02 >= rocking
    with pytest.raises(ValueError, match="speed_margin"):
        RolloutSpec(speed_margin=0.3)
    fell = {**ell, "fell": True, "j": 7.0}
    assert cost_against(fell, ell, spec) == 7.0
    with pytest.raises(ValueError, match="elliptic reference"):
        cost_against(ell, {**ell, "roll_amplitude": float("nan")}, spec)
    # a flat elliptic (amplitude under 1 mrad) is floored, not divided by zero
    tiny = {**ell, "roll_amplitude": 0.0}
    assert np.isfinite(cost_against(ell, tiny, spec))
    # the older objectives need no reference
    assert cost_against({**ell, "j": 3.0}, ell, TILT_SPEC) == 3.0
    with pytest.raises(ValueError, match="objective"):
        RolloutSpec(objective="fast")


def test_mirrored_library_cells():
    rng = np.random.default_rng(3)
    cells = {}
    for i, j in learned_cells():
        w = np.exp(rng.normal(0, 0.5, (4, 6)))
        cells[f"{i},{j}"] = {"status": "done", "weights": w.tolist()}
    lib = build_library(TrajectoryLibrary.load(UNIT_LIBRARY), cells)
    assert np.allclose(lib.mirrored().weights, lib.weights)
    for v in (0.556, -0.3):
        for r in (0.111, 0.5, 1.0):
            assert np.allclose(lib.weights_at(v, -r), lib.weights_at(v, r)[list(MIRROR_LEGS)])


def _walk(weights, v, r, meta, seconds=3.0):
    tr = WalkTrace()
    out = run_walk(
        v,
        r,
        seconds,
        stand_seconds=0.3,
        controller=GaitController(cell_library(weights, meta)),
        trace=tr,
    )
    return out, np.array(tr.roll), np.array(tr.pitch)


def _mirror_error(roll_a, pitch_a, roll_b, pitch_b) -> float:
    """Largest of |roll_a(t) + roll_b(t - T/2)|, |pitch_a(t) - pitch_b(t - T/2)| over the
    steady part. The mirror robot trots with the other diagonal pair first, so its motion is
    the mirror image half a trot cycle (T/2 = 0.2 s = 40 ticks) later."""
    s, s2 = slice(400, 560), slice(360, 520)
    return max(np.abs(roll_a[s] + roll_b[s2]).max(), np.abs(pitch_a[s] - pitch_b[s2]).max())


def test_mirrored_weights_give_mirrored_motion():
    """Asymmetric weights at (v̂, r̂) and their mirror at (v̂, −r̂): roll and yaw rate change
    sign, pitch and forward speed stay (in the steady gait, half a cycle apart)."""
    meta = TrajectoryLibrary.load(UNIT_LIBRARY).meta
    w = np.array(
        [
            [1, 2.0, 0.7, 1.5, 0.8, 1],
            [1, 0.6, 1.8, 0.9, 1.4, 1],
            [1, 1.3, 1.1, 0.5, 2.2, 1],
            [1, 0.9, 0.6, 1.7, 1.0, 1],
        ]
    )
    a, ra, pa = _walk(w, 0.556, 0.5, meta)
    b, rb, pb = _walk(mirror_weights(w), 0.556, -0.5, meta)
    c, rc, pc = _walk(w, 0.556, -0.5, meta)  # not mirrored
    assert not (a["fell"] or b["fell"] or c["fell"])
    ma, mb = a["measured"], b["measured"]
    assert mb["yaw_rate"] == pytest.approx(-ma["yaw_rate"], rel=0.05)
    assert mb["forward_speed"] == pytest.approx(ma["forward_speed"], rel=0.05)
    assert mb["roll_amplitude"] == pytest.approx(ma["roll_amplitude"], rel=0.25)
    assert mb["pitch_amplitude"] == pytest.approx(ma["pitch_amplitude"], rel=0.15)
    err_mirrored = _mirror_error(ra, pa, rb, pb)
    err_plain = _mirror_error(ra, pa, rc, pc)
    assert err_mirrored < 0.5 * ma["pitch_amplitude"]
    assert err_mirrored < 0.5 * err_plain


_CHILD = """
import sys
from quadteleop.gaitlearn.ars import ARSConfig
from quadteleop.gaitlearn.learn import LearnConfig, LocalPool, learn_library
from quadteleop.gaitlearn.objective import RolloutSpec
spec = RolloutSpec(stand_seconds=0.3, walk_seconds=1.4, skip_seconds=0.8)
cfg = LearnConfig(iterations=4, seed_factor=1, spec=spec,
                  ars=ARSConfig(n_directions=2, top_b=1, step=0.15, noise=0.2))
learn_library(sys.argv[1], [(7, 5), (8, 5)], cfg, pool=LocalPool(1))
"""


def _cfg4():
    return LearnConfig(iterations=4, seed_factor=1, spec=FAST_SPEC, ars=FAST_ARS)


def test_resume_after_kill_and_library_never_partial(tmp_path):
    out = tmp_path / "lib.json"
    ck = checkpoint_path(out)
    proc = subprocess.Popen([sys.executable, "-c", _CHILD, str(out)])
    seen_library = 0
    try:
        deadline = time.time() + 120
        while time.time() < deadline:
            if out.exists():  # whenever the library exists it is complete
                TrajectoryLibrary.load(out)
                seen_library += 1
            if ck.exists():
                st = load_checkpoint(ck)
                if (
                    "7,5" in st["cells"]
                    and st["current"]
                    and st["current"]["ars"]["iteration"] >= 1
                ):
                    break
            time.sleep(0.05)
        else:
            pytest.fail("the learner made no progress")
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    st = load_checkpoint(ck)
    done_before = st["current"]["ars"]["iteration"]
    assert done_before >= 1 and st["cells"]["7,5"]["status"] == "done"
    TrajectoryLibrary.load(out)  # the library left by the killed run is whole
    events = []
    state = learn_library(
        out,
        [(7, 5), (8, 5)],
        _cfg4(),
        pool=LocalPool(1),
        progress=lambda e, info: events.append((e, info)),
    )
    starts = [info for e, info in events if e == "cell_start"]
    assert [s["cell"] for s in starts] == ["8,5"]  # the finished cell is not redone
    assert starts[0]["done_iterations"] == done_before  # the cell goes on where it stopped
    assert state["cells"]["8,5"]["status"] == "done"
    assert state["cells"]["8,5"]["iterations"] == 4
    assert len(state["cells"]["8,5"]["history"]) == 4
    lib = TrajectoryLibrary.load(out)
    assert set(lib.meta["learned_cells"]) == {"7,5", "8,5"}


def test_resume_gives_the_same_result_as_one_run(tmp_path):
    cfg = LearnConfig(iterations=2, seed_factor=1, spec=FAST_SPEC, ars=FAST_ARS)
    pool = LocalPool(1)
    try:
        one = learn_library(tmp_path / "a.json", [CELL], cfg, pool=pool)
        part = learn_library(tmp_path / "b.json", [CELL], cfg, pool=pool, stop_after=1)
        assert "7,5" not in part["cells"]
        two = learn_library(tmp_path / "b.json", [CELL], cfg, pool=pool)
    finally:
        pool.close()
    assert np.allclose(one["cells"]["7,5"]["theta"], two["cells"]["7,5"]["theta"], atol=1e-6)


def test_partial_files_are_rejected(tmp_path):
    good = tmp_path / "lib.json"
    TrajectoryLibrary.load(UNIT_LIBRARY).save(good)
    text = good.read_text()
    torn = tmp_path / "torn.json"
    torn.write_text(text[: len(text) // 2])
    with pytest.raises(LibraryError):
        TrajectoryLibrary.load(torn)
    ck = tmp_path / "x.json.ckpt.json"
    ck.write_text('{"format": "quadteleop-gaitlearn-checkpoint", "cells": {')
    with pytest.raises(ValueError):
        load_checkpoint(ck)


def test_checkpoint_with_other_settings_is_refused(tmp_path):
    cfg = LearnConfig(iterations=1, seed_factor=1, spec=FAST_SPEC, ars=FAST_ARS)
    pool = LocalPool(1)
    try:
        learn_library(tmp_path / "a.json", [CELL], cfg, pool=pool, stop_after=0)
        with pytest.raises(ValueError, match="other settings"):
            learn_library(
                tmp_path / "a.json",
                [CELL],
                LearnConfig(iterations=3, spec=FAST_SPEC, ars=FAST_ARS),
                pool=pool,
            )
    finally:
        pool.close()


def test_grid_constants():
    assert len(GRID_V) == 10 and len(GRID_R) == 10


def test_mirror_safe_choice_ships_the_best_worse_side():
    from quadteleop.gaitlearn.learn import mirror_safe_choice

    # the best point at r̂ falls at −r̂ (its fall penalty is the largest cost): not shipped
    assert mirror_safe_choice([700.0, 720.0, 800.0], [5000.0, 730.0, 760.0]) == 1
    # equal worse sides: the lower J at r̂ wins; a NaN mirror cost never wins
    assert mirror_safe_choice([700.0, 720.0], [720.0, 710.0]) == 0
    assert mirror_safe_choice([700.0, 720.0], [float("nan"), 900.0]) == 1
    # a fall loses to any walk, even one that costs more (a slow walk against a speed wall)
    assert mirror_safe_choice([700.0, 8600.0], [4300.0, 8800.0], [True, False]) == 1
    assert mirror_safe_choice([700.0, 720.0], [4300.0, 4000.0], [True, True]) == 1
    with pytest.raises(ValueError):
        mirror_safe_choice([700.0], [])
    with pytest.raises(ValueError):
        mirror_safe_choice([700.0], [710.0], [False, True])


def test_schedule_refines_the_previous_pass_and_resumes(tmp_path):
    from quadteleop.gaitlearn.learn import Pass, learn_schedule, pass_path
    from quadteleop.gaitlearn.report import schedule_timing

    out = tmp_path / "lib.json"
    passes = [Pass(1), Pass(1, pitch_weight=2.0, speed_wall=0.22, wall_penalty=50.0)]
    cfg = LearnConfig(seed_factor=1, spec=FAST_SPEC, ars=FAST_ARS)
    pool = LocalPool(2)
    try:
        states = learn_schedule(out, passes, [CELL], cfg, pool=pool)
        first = pass_path(out, 0, 2)
        assert first != out and first.exists() and out.exists()
        p1, p2 = (s["cells"]["7,5"] for s in states)
        assert "base" not in p1["start_candidates"]  # the unit library has no learned cell
        assert p2["start_candidates"][:2] == ["unit", "base"]
        # the second pass's base candidate is the first pass's shipped cell
        assert np.allclose(TrajectoryLibrary.load(first).weights[7, 5], p1["weights"])
        spec2 = states[1]["config"]["spec"]
        assert (spec2["pitch_weight_rel"], spec2["speed_wall"], spec2["wall_penalty"]) == (
            2.0,
            0.22,
            50.0,
        )
        assert np.allclose(TrajectoryLibrary.load(out).weights[7, 5], p2["weights"])
        t = schedule_timing(states)
        assert t["rollouts"] == states[0]["rollouts"] + states[1]["rollouts"]
        assert [x["rollouts"] for x in t["passes"]] == [s["rollouts"] for s in states]
        # started again: both passes are finished, nothing is re-run
        again = learn_schedule(out, passes, [CELL], cfg, pool=pool)
        assert [s["rollouts"] for s in again] == [s["rollouts"] for s in states]
    finally:
        pool.close()
    with pytest.raises(ValueError):
        learn_schedule(out, [], [CELL], cfg)


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--speed-wall-penalty", "100"], "--schedule single"),
        (["--objective", "tilt"], "--schedule single"),
        (["--iterations", "0"], "at least 1"),
        (["--mirror-repair", "-1"], "mirror_repair must be"),
    ],
)
def test_learn_gaits_cli_refuses_conflicting_schedule_options(tmp_path, extra, message):
    out = subprocess.run(
        [sys.executable, "-m", "quadteleop.cli", "learn-gaits", "--schedule", "refine"]
        + extra
        + ["--out", str(tmp_path / "lib.json")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode != 0 and message in out.stderr
    assert not (tmp_path / "lib.json").exists()


class _EdgeCellPool:
    """A stand-in rollout pool for the mirror repair, like the grid's edge cells: at r̂ every
    point walks, at a cost that pulls θ0 towards 1; at −r̂ a point with θ0 > 0.25 falls (the
    sooner the larger θ0), so the best points ARS finds stand on one side only."""

    def __init__(self, spec: RolloutSpec) -> None:
        self.t = counted_steps(spec)
        self.fall_penalty = spec.fall_penalty

    def _one(self, weights, v, r) -> dict:
        nan = float("nan")
        base = {"j": nan, "j_paper": nan, "speed": 0.3, "speed_cmd": 0.3, "pitch_amplitude": 0.01}
        if weights is None:  # the elliptic reference
            return {**base, "energy": 1.0, "roll_amplitude": 0.01, "speed_error": 0.0, "fell": False}
        w = np.asarray(weights)
        th0 = theta_from_weights(w if r > 0 else mirror_weights(w))[0]  # the cell's own θ0
        if r < 0 and th0 > 0.25:
            j = self.fall_penalty * self.t * (2 - max(0.0, 1.25 - th0))
            return {**base, "j": j, "energy": nan, "roll_amplitude": nan, "pitch_amplitude": nan,
                    "speed_error": nan, "fell": True}
        q = 0.5 + 2.0 * (th0 - 1.0) ** 2
        return {**base, "energy": 1.0, "roll_amplitude": 0.01 * q, "speed_error": 0.0, "fell": False}

    def map(self, jobs):
        return [self._one(w, v, r) for w, v, r, _spec, _meta in jobs]

    def close(self) -> None:
        pass


def test_mirror_repair_finds_a_point_that_stands_on_both_sides(tmp_path):
    cfg = LearnConfig(iterations=4, seed_factor=1, spec=FAST_SPEC, ars=FAST_ARS, mirror_repair=6)
    state = learn_library(tmp_path / "lib.json", [CELL], cfg, pool=_EdgeCellPool(FAST_SPEC))
    rec = state["cells"]["7,5"]
    m = rec["mirror"]
    # the three best points ARS found all fall mirrored (θ0 > 0.25), so the repair ran ...
    assert all(m["mirror_fell"][:3]) and all(c["theta"][0] > 0.25 for c in m["candidates"][:3])
    rep = m["repair"]
    assert rep["done"] and rep["iterations"] == 6
    assert rep["rollouts"] == 2 * (1 + 6 * 2 * FAST_ARS.n_directions)
    # ... and its best point, which stands on both sides and beats the unit weights, ships
    assert m["chosen"] == len(m["candidates"]) - 1
    shipped = np.asarray(rec["theta"])
    assert np.allclose(shipped, m["candidates"][-1]["theta"]) and 0 < shipped[0] <= 0.25
    assert not rep["best"]["fell"] and not m["mirror_fell"][-1]
    assert max(m["j"][-1], m["j_mirror"][-1]) < rec["unit"]["j"]
    assert rec["learned"]["j"] == pytest.approx(m["j"][-1])
    assert m["learned"]["j"] == pytest.approx(m["j_mirror"][-1])
    # without the repair the cell falls back to the unit weights: they stand, but cost more
    cfg0 = LearnConfig(iterations=4, seed_factor=1, spec=FAST_SPEC, ars=FAST_ARS, mirror_repair=0)
    st0 = learn_library(tmp_path / "lib0.json", [CELL], cfg0, pool=_EdgeCellPool(FAST_SPEC))
    m0 = st0["cells"]["7,5"]["mirror"]
    assert "repair" not in m0 and not m0["mirror_fell"][m0["chosen"]]
    assert np.allclose(st0["cells"]["7,5"]["theta"], 0.0)
    with pytest.raises(ValueError, match="mirror_repair"):
        LearnConfig(mirror_repair=-1)
