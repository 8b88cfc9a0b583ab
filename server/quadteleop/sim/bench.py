"""Real-time factor benchmark: our simulator against pybullet's laikago, in one process, one core."""

from __future__ import annotations

import os
import time

import pybullet as pb
import pybullet_data


def _pin_one_core() -> int | None:
    if hasattr(os, "sched_setaffinity"):
        core = sorted(os.sched_getaffinity(0))[0]
        os.sched_setaffinity(0, {core})
        return core
    return None


def laikago_rtf(seconds: float) -> float:
    """Simulated/wall seconds of pybullet_data's laikago_toes.urdf at 240 Hz on a plane."""
    cid = pb.connect(pb.DIRECT)
    try:
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
        pb.setGravity(0, 0, -9.81, physicsClientId=cid)
        pb.setTimeStep(1.0 / 240.0, physicsClientId=cid)
        pb.loadURDF("plane.urdf", physicsClientId=cid)
        pb.loadURDF("laikago/laikago_toes.urdf", [0, 0, 0.5], [0, 0.5**0.5, 0.5**0.5, 0],
                    physicsClientId=cid)
        n = round(seconds * 240)
        t0 = time.perf_counter()
        for _ in range(n):
            pb.stepSimulation(physicsClientId=cid)
        return n / 240.0 / (time.perf_counter() - t0)
    finally:
        pb.disconnect(physicsClientId=cid)


def stoch2_rtf(seconds: float, gait: str = "bezier", v: float = 0.5, r: float = 0.0) -> dict:
    """Real-time factor of the whole walking loop (gait controller + IK + PD + physics)."""
    from quadteleop.gait.controller import GaitController
    from quadteleop.sim.backend import PybulletBackend

    with PybulletBackend(profile=True) as sim:
        ctl = GaitController(gait)
        sim.reset()
        n = round(seconds / sim.control_dt)
        t_ctl = 0.0
        t0 = time.perf_counter()
        for _ in range(n):
            a = time.perf_counter()
            q = ctl.step(v, r)
            t_ctl += time.perf_counter() - a
            sim.send_joint_targets(q)
            sim.step()
        wall = time.perf_counter() - t0
        physics = sim.physics_seconds
    return {
        "rtf": n * sim.control_dt / wall,
        "controller_share": t_ctl / wall,
        "physics_share": physics / wall,
        "us_per_control_period": wall / n * 1e6,
        "physics_us_per_control_period": physics / n * 1e6,
        "physics_only_rtf_bound": n * sim.control_dt / physics,
    }


def run_rtf_benchmark(seconds: float = 20.0) -> dict:
    """Both real-time factors and their ratio, measured back to back on one pinned core."""
    core = _pin_one_core()
    base = laikago_rtf(seconds)
    ours = stoch2_rtf(seconds)
    base2 = laikago_rtf(seconds)  # again, to see the machine's drift
    laikago = (base + base2) / 2
    return {
        "core": core,
        "simulated_seconds": seconds,
        "stoch2_rtf": ours["rtf"],
        "stoch2_controller_share": ours["controller_share"],
        "stoch2_physics_share": ours["physics_share"],
        "stoch2_us_per_control_period": ours["us_per_control_period"],
        "stoch2_physics_us_per_control_period": ours["physics_us_per_control_period"],
        "stoch2_physics_only_rtf_bound": ours["physics_only_rtf_bound"],
        "laikago_240hz_rtf": laikago,
        "ratio_stoch2_over_laikago": ours["rtf"] / laikago,
    }


#: (label, outer iterations, inner iterations on the loop-closure rows); the first is the reference
SOLVER_SETTINGS = (("50x1", 50, 1), ("20x1", 20, 1), ("10x2", 10, 2))
SOLVER_CELLS = ((0.5, 0.0), (-0.5, 0.0), (0.5, 0.5), (1.0, 1.0), (-1.0, -0.556), (0.111, 0.111))
SOLVER_METRICS = ("forward_speed", "yaw_rate", "roll_amplitude", "pitch_amplitude")


def solver_convergence(seconds: float = 5.0, gait: str | None = None) -> dict:
    """Walk the same cells under each solver setting; errors against the 50-iteration walk.

    Per setting: the ``run_walk`` measurements per cell, the mean absolute deviation of each
    metric from the reference setting's, and pybullet's stepping time per control period
    (µs, from the same walks). Run pinned to one core.
    """
    from quadteleop.gait.controller import DEFAULT_GAIT
    from quadteleop.sim.backend import PybulletBackend
    from quadteleop.sim.walk import run_walk

    _pin_one_core()
    gait = gait or DEFAULT_GAIT
    out: dict = {"gait": gait, "seconds": seconds, "cells": [list(c) for c in SOLVER_CELLS],
                 "settings": {}}
    for label, outer, inner in SOLVER_SETTINGS:
        rows, physics, ticks = [], 0.0, 0
        for v, r in SOLVER_CELLS:
            with PybulletBackend(profile=True, solver_iterations=outer,
                                 solver_inner_iterations=inner) as sim:
                m = run_walk(v, r, seconds, gait=gait, backend=sim)
                physics += sim.physics_seconds
                ticks += round(sim.read_state().t / sim.control_dt)
            rows.append({k: m["measured"][k] for k in SOLVER_METRICS})
        out["settings"][label] = {
            "iterations": outer,
            "inner_iterations": inner,
            "physics_us_per_control_period": physics / ticks * 1e6,
            "walks": rows,
        }
    ref = out["settings"][SOLVER_SETTINGS[0][0]]["walks"]
    for entry in out["settings"].values():
        entry["mean_abs_error"] = {
            k: sum(abs(w[k] - r0[k]) for w, r0 in zip(entry["walks"], ref)) / len(ref)
            for k in SOLVER_METRICS
        }
    return out
