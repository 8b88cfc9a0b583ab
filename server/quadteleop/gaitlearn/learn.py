"""Learn the trajectory library: ARS per cell over the (v̂, r̂) grid, with mirror symmetry,
warm starts, resumable checkpoints and a process pool (or a Ray cluster) for the rollouts.

* **Parameters** (:func:`weights_from_theta`): per leg, the log of the swing weights
  w1..w5 with w0 = 1 (a rational Bézier is unchanged by a common scale of its weights, so one
  weight per leg is redundant). θ has 4 legs × 5 = 20 numbers; w = exp(θ) is positive by
  construction. (A 16-number variant, w0 = w5 = 1, is accepted too.) The stance stays the
  straight line of ``gait/trajectory.py``.
* **Grid and symmetry**: only the 50 cells with r̂ > 0 are learned (the grid has no r̂ = 0);
  the cell at −r̂ gets the mirrored weights (left and right legs swapped,
  :data:`~quadteleop.gait.library.MIRROR_LEGS`), as :meth:`TrajectoryLibrary.mirrored` does.
* **Order and warm start**: two seed cells (v̂ = ±0.556, r̂ = 0.111) start from the unit
  weights with ``seed_factor`` × the iterations; the other cells follow in breadth-first order
  over the grid, each starting from the best (by J) of up to two already-learned grid
  neighbours and the unit weights (evaluated in one parallel batch, together with the
  elliptic baseline for the report); when the base library is a learned one (refining it,
  as every pass of a schedule after the first does), the base's own weights for the cell are
  a start candidate too.
* **Mirror check**: the cell ships, of the three best points ARS evaluated (and, as
  fall-backs, its start point and the unit weights), the one whose worse side is best, max(J at r̂, J of the mirrored weights at −r̂), because the library
  fills −r̂ with them and the simulated robot is not exactly symmetric
  (:func:`mirror_safe_choice`; four to six extra rollouts per cell).
* **Mirror repair**: when every one of those best points falls on one side, the cell runs
  ``mirror_repair`` (8) more ARS iterations on the two-sided cost max(J at r̂, J of the
  mirrored weights at −r̂), from its best point, and the repair's best point joins the
  candidates (16 rollouts an iteration, at the few edge cells that need it).
* **Schedules** (:func:`learn_schedule`, :data:`SCHEDULES`): passes run in order, each
  refining the library the one before wrote, each with its own checkpoint.
* **Resume**: after every ARS iteration the run's state (finished cells, the current cell's
  ARS state) is written atomically to ``<out>.ckpt.json``; a killed run started again with
  the same settings continues from the last finished iteration. The library file is rewritten
  atomically after each finished cell (untouched cells keep the base library's weights).
* **Pools**: :class:`LocalPool` (fork-started processes, one pybullet client each) or
  :class:`RayPool` (one Ray actor per worker, on a local instance or at an address).
"""

from __future__ import annotations

import json
import multiprocessing as mp
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from quadteleop.fileio import atomic_write_json, default_workers
from quadteleop.gait.controller import UNIT_LIBRARY
from quadteleop.gait.library import GRID_R, GRID_V, MIRROR_LEGS, N_WEIGHTS, TrajectoryLibrary
from quadteleop.gaitlearn.ars import ARS, ARSConfig
from quadteleop.gaitlearn.objective import N_LEGS, RolloutSpec, cost_against, rollout

CKPT_FORMAT = "quadteleop-gaitlearn-checkpoint"
N_THETA = N_LEGS * (N_WEIGHTS - 1)
SEED_CELLS = ((0.556, 0.111), (-0.556, 0.111))


def weights_from_theta(theta: np.ndarray) -> np.ndarray:
    """(4, 6) Bézier weights from θ, legs in LEG_NAMES order: 16 numbers = log w1..w4 per leg
    (w0 = w5 = 1), or 20 numbers = log w1..w5 per leg (w0 = 1)."""
    theta = np.asarray(theta, dtype=float)
    free = theta.size // N_LEGS
    if theta.size % N_LEGS or free not in (N_WEIGHTS - 2, N_WEIGHTS - 1):
        raise ValueError(
            f"θ needs {N_LEGS * (N_WEIGHTS - 2)} or {N_LEGS * (N_WEIGHTS - 1)} numbers"
        )
    w = np.exp(theta.reshape(N_LEGS, free))
    ones = np.ones((N_LEGS, 1))
    return np.concatenate([ones, w] + ([ones] if free == N_WEIGHTS - 2 else []), axis=1)


def theta_from_weights(weights: np.ndarray) -> np.ndarray:
    """Inverse of :func:`weights_from_theta` (20 numbers; weights rescaled per leg to w0 = 1)."""
    w = np.asarray(weights, dtype=float)
    w = w / w[:, :1]
    return np.log(w[:, 1:]).reshape(-1)


def mirror_weights(weights: np.ndarray) -> np.ndarray:
    """(4, 6) weights of the mirror-image cell: left and right legs swapped."""
    return np.asarray(weights)[list(MIRROR_LEGS)].copy()


def learned_cells() -> list[tuple[int, int]]:
    """Grid indices (i, j) learned directly: every v̂, r̂ > 0."""
    return [(i, j) for i in range(len(GRID_V)) for j in range(len(GRID_R)) if GRID_R[j] > 0]


def cell_key(i: int, j: int) -> str:
    return f"{i},{j}"


def parse_cells(text: str | None) -> list[tuple[int, int]]:
    """``--cells``: ``all`` (default), or ``v:r`` pairs of commands, comma-separated
    (``0.556:0.111,1:0.333``); each snaps to the nearest grid cell, r̂ < 0 to its mirror."""
    if not text or text == "all":
        return learned_cells()
    out = []
    for part in text.split(","):
        v, r = (float(x) for x in part.split(":"))
        i = int(np.argmin(np.abs(GRID_V - v)))
        j = int(np.argmin(np.abs(GRID_R - abs(r))))
        if GRID_R[j] <= 0:
            j = int(np.argmin(np.abs(GRID_R - 0.111)))
        if (i, j) not in out:
            out.append((i, j))
    return out


def cell_order(cells: Iterable[tuple[int, int]]) -> list[tuple[int, int]]:
    """Breadth-first order from the seed cells over the 4-neighbour grid (see module doc)."""
    todo = set(cells)
    seeds = []
    for v, r in SEED_CELLS:
        s = (int(np.argmin(np.abs(GRID_V - v))), int(np.argmin(np.abs(GRID_R - r))))
        if s in todo:
            seeds.append(s)
    if not seeds:
        seeds = [min(todo, key=lambda c: (abs(GRID_V[c[0]] - 0.556), GRID_R[c[1]]))] if todo else []
    order, frontier = [], list(seeds)
    seen = set(seeds)
    while frontier:
        nxt = []
        for c in frontier:
            order.append(c)
            i, j = c
            for n in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
                if n in todo and n not in seen:
                    seen.add(n)
                    nxt.append(n)
        frontier = nxt
    order += sorted(todo - set(order))
    return order


#: how many of a cell's best points the mirror check walks at −r̂
MIRROR_CANDIDATES = 3


def mirror_safe_choice(
    j: Sequence[float], j_mirror: Sequence[float], fell: Sequence[bool] | None = None
) -> int:
    """Index of the point to ship, given its cost ``j`` at r̂ and ``j_mirror`` at −r̂.

    The library fills the −r̂ cell with the mirrored weights, so a cell is as good as its
    worse side: choose the lowest max(J, J_mirror). The simulated robot is not exactly
    symmetric, and at the grid's edge a shape that walks well at r̂ can fall at −r̂.
    ``fell[k]``: candidate k falls on either side; such a point is only chosen when every
    candidate falls, whatever the costs (with a speed wall, a slow walk can cost more than a
    fall's penalty). Ties go to the lower ``j`` (the list is sorted by it).
    """
    if len(j) != len(j_mirror) or not j or (fell is not None and len(fell) != len(j)):
        raise ValueError("need one mirrored cost (and fall flag) per candidate")
    falls = list(fell) if fell is not None else [False] * len(j)
    worse = [max(a, b) if np.isfinite(b) else np.inf for a, b in zip(j, j_mirror)]
    return min(range(len(j)), key=lambda k: (bool(falls[k]), worse[k]))


# -- rollout pools ---------------------------------------------------------------------------
Job = tuple  # (weights (4, 6) list or None for elliptic, v, r, spec dict, meta dict)

_worker_backend = None


def _init_worker() -> None:
    global _worker_backend
    from quadteleop.sim.backend import PybulletBackend

    _worker_backend = PybulletBackend()


def run_job(job: Job, backend=None) -> dict:
    """Run one rollout job (in a worker process, a Ray actor or in-process)."""
    weights, v, r, spec, meta = job
    w = None if weights is None else np.asarray(weights, dtype=float)
    return rollout(
        w,
        v,
        r,
        RolloutSpec.from_dict(spec),
        meta,
        backend=backend if backend is not None else _worker_backend,
    )


def _run_job_in_worker(job: Job) -> dict:
    return run_job(job)


class LocalPool:
    """Rollouts over ``workers`` local processes (``workers=1``: in this process)."""

    def __init__(self, workers: int | None = None) -> None:
        self.workers = workers or default_workers()
        self.name = f"local×{self.workers}"
        if self.workers == 1:
            from quadteleop.sim.backend import PybulletBackend

            self._backend = PybulletBackend()
            self._pool = None
        else:
            self._pool = mp.get_context("fork").Pool(self.workers, initializer=_init_worker)

    def map(self, jobs: Sequence[Job]) -> list[dict]:
        if self._pool is None:
            return [run_job(j, self._backend) for j in jobs]
        return self._pool.map(_run_job_in_worker, jobs, chunksize=1)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool.join()
        else:
            self._backend.close()


class RayPool:
    """Rollouts over ``workers`` Ray actors, each with its own pybullet backend.

    ``address=None`` starts a local Ray instance; ``"auto"`` or ``"ray://host:10001"`` joins a
    cluster (its nodes need this package installed, e.g. through a runtime environment).
    """

    def __init__(self, workers: int | None = None, address: str | None = None) -> None:
        import ray

        self._ray = ray
        self._own = not ray.is_initialized()
        if self._own:
            if address:
                ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
            else:
                ray.init(
                    num_cpus=workers or default_workers(),
                    include_dashboard=False,
                    ignore_reinit_error=True,
                    log_to_driver=False,
                )
        n = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        self.workers = n
        self.name = f"ray×{n}" + (f"@{address}" if address else "")

        @ray.remote(num_cpus=1)
        class RolloutActor:
            def __init__(self) -> None:
                from quadteleop.sim.backend import PybulletBackend

                self.backend = PybulletBackend()

            def run(self, job: Job) -> dict:
                return run_job(job, self.backend)

        self._actors = [RolloutActor.remote() for _ in range(n)]

    def map(self, jobs: Sequence[Job]) -> list[dict]:
        from ray.util import ActorPool

        pool = ActorPool(self._actors)
        return list(pool.map(lambda a, j: a.run.remote(j), list(jobs)))

    def close(self) -> None:
        for a in self._actors:
            self._ray.kill(a)
        if self._own:
            self._ray.shutdown()


# -- the learner ------------------------------------------------------------------------------
@dataclass
class LearnConfig:
    """Settings of a run; a checkpoint is only resumed with the same settings."""

    #: 12 per cell fits all 100 cells in the 20-minute budget on 2 idle cores (docs/gaitlearn.md)
    iterations: int = 12
    seed_factor: int = 3
    seed: int = 0
    #: before a cell is finished, walk its best points mirrored at −r̂ (the cell the library
    #: fills with them) and ship the one whose worse side is best (see :func:`mirror_safe_choice`)
    mirror_check: bool = True
    #: ARS iterations of the two-sided repair at a cell whose best points all fall on one
    #: side (0: no repair; only with the mirror check)
    mirror_repair: int = 8
    spec: RolloutSpec = field(default_factory=RolloutSpec)
    ars: ARSConfig = field(default_factory=ARSConfig)

    def __post_init__(self) -> None:
        if not (isinstance(self.mirror_repair, int) and self.mirror_repair >= 0):
            raise ValueError(f"mirror_repair must be an integer >= 0, got {self.mirror_repair!r}")

    def as_dict(self) -> dict:
        return {
            "iterations": self.iterations,
            "seed_factor": self.seed_factor,
            "seed": self.seed,
            "mirror_check": self.mirror_check,
            "mirror_repair": self.mirror_repair if self.mirror_check else 0,
            "spec": self.spec.as_dict(),
            "ars": self.ars.as_dict(),
            "parameters": "per-leg log w1..w5, w0 = 1 (20)",
        }


def checkpoint_path(out: Path) -> Path:
    return out.with_name(out.name + ".ckpt.json")


def load_checkpoint(path: Path) -> dict | None:
    """The checkpoint at ``path``, or None if there is none (a torn file cannot exist: it is
    written by rename)."""
    if not path.exists():
        return None
    data = json.loads(path.read_text(encoding="utf-8"))
    if data.get("format") != CKPT_FORMAT:
        raise ValueError(f"{path} is not a gait-learning checkpoint")
    return data


def build_library(
    base: TrajectoryLibrary, cells: dict, config: dict | None = None
) -> TrajectoryLibrary:
    """Base library with every finished cell (and its mirror) replaced by the learned weights."""
    w = base.weights.copy()
    done = []
    for key, rec in cells.items():
        if rec.get("status") != "done":
            continue
        i, j = (int(x) for x in key.split(","))
        cw = np.asarray(rec["weights"], dtype=float)
        w[i, j] = cw
        w[i, base.mirror_index(j)] = mirror_weights(cw)
        done.append(key)
    meta = {
        "name": "learned",
        "source": "quadteleop learn-gaits (ARS)",
        "stride_gain": list(base.stride_gain),
        "turn_gain": base.turn_gain,
        "calibration": "stride/turn gains of the base library " + str(base.meta.get("name")),
        "learned_cells": sorted(done),
        "mirrored": "r̂ < 0 cells mirror r̂ > 0 (legs swapped)",
    }
    if config:
        meta["learning"] = config
    return TrajectoryLibrary(w, base.grid_v.copy(), base.grid_r.copy(), meta)


ProgressFn = Callable[[str, dict], None]


def learn_library(
    out: str | Path,
    cells: Sequence[tuple[int, int]] | None = None,
    config: LearnConfig | None = None,
    pool: LocalPool | RayPool | None = None,
    base: str | Path = UNIT_LIBRARY,
    progress: ProgressFn | None = None,
    restart: bool = False,
    stop_after: int | None = None,
) -> dict:
    """Learn ``cells`` (grid indices with r̂ > 0; default all 50) and write the library ``out``.

    Returns the checkpoint dict (per-cell records, timings). ``progress(event, info)`` is called
    with ``"cell_start"``, ``"iteration"`` and ``"cell_done"``. ``stop_after`` stops after that
    many ARS iterations in this call (for tests of resuming).
    """
    out = Path(out)
    config = config or LearnConfig()
    cfg_dict = config.as_dict()
    base_lib = TrajectoryLibrary.load(base)
    meta = {"stride_gain": list(base_lib.stride_gain), "turn_gain": base_lib.turn_gain}
    ck_path = checkpoint_path(out)
    state = None if restart else load_checkpoint(ck_path)
    if state is not None and state["config"] != json.loads(json.dumps(cfg_dict)):
        raise ValueError(
            f"checkpoint {ck_path} was made with other settings; use --restart to start over"
        )
    if state is None:
        state = {
            "format": CKPT_FORMAT,
            "config": cfg_dict,
            "cells": {},
            "current": None,
            "wall_seconds": 0.0,
            "rollouts": 0,
        }
    order = cell_order(cells if cells is not None else learned_cells())
    own_pool = pool is None
    pool = pool or LocalPool()
    spec_d = config.spec.as_dict()
    iters_done_here = 0
    t_run = time.perf_counter()
    wall_before = float(state.get("wall_seconds", 0.0))

    def save() -> None:
        state["wall_seconds"] = wall_before + time.perf_counter() - t_run
        atomic_write_json(ck_path, state)

    def evaluate(points: Sequence[np.ndarray | None], v: float, r: float) -> list[dict]:
        """Rollouts of ``points`` (None: the elliptic), each ``j`` scored against the cell's
        elliptic rollout (the current cell's, or the first point's when that is None)."""
        jobs = [
            (None if p is None else weights_from_theta(p).tolist(), v, r, spec_d, meta)
            for p in points
        ]
        res = pool.map(jobs)
        state["rollouts"] += len(jobs)
        cur = state.get("current")
        ref = res[0] if points[0] is None else (cur or {}).get("elliptic")
        if ref is None:
            raise RuntimeError("no elliptic reference for this cell")
        for x in res:
            x["j"] = cost_against(x, ref, config.spec)
        if cur is not None:
            cur["rollouts"] = cur.get("rollouts", 0) + len(jobs)
            for p, x in zip(points, res):  # the measurements of the best point so far
                best = cur.get("best")
                if p is not None and (best is None or x["j"] < best["j"]):
                    cur["best"] = x
                if p is not None and np.isfinite(x["j"]):
                    top = cur.setdefault("top", [])
                    top.append({"theta": np.asarray(p).tolist(), "result": x})
                    top.sort(key=lambda t: t["result"]["j"])
                    del top[MIRROR_CANDIDATES:]
        return res

    def mirror_check(v: float, r: float) -> dict | None:
        """Walk the cell's best points mirrored at −r̂; choose by :func:`mirror_safe_choice`."""
        cur = state["current"]
        top = list(cur.get("top") or [])
        if not config.mirror_check or not top:
            return None
        # fall-backs: the cell's start point and the unit weights, if not among the best
        fallbacks = [(np.zeros(N_THETA), cur.get("unit"))]
        if "start_theta" in cur:
            fallbacks.insert(0, (np.asarray(cur["start_theta"]), cur.get("start")))
        for theta, res in fallbacks:
            if res is not None and not any(np.allclose(t["theta"], theta) for t in top):
                top.append({"theta": theta.tolist(), "result": res})
        if "mirror" not in cur:
            jobs = [(None, v, -r, spec_d, meta)] + [
                (mirror_weights(weights_from_theta(t["theta"])).tolist(), v, -r, spec_d, meta)
                for t in top
            ]
            res = pool.map(jobs)
            state["rollouts"] += len(jobs)
            cur["rollouts"] = cur.get("rollouts", 0) + len(jobs)
            js = [cost_against(x, res[0], config.spec) for x in res[1:]]
            fell = [bool(t["result"]["fell"] or x["fell"]) for t, x in zip(top, res[1:])]
            k = mirror_safe_choice([t["result"]["j"] for t in top], js, fell)
            cur["mirror"] = {
                "candidates": top,
                "chosen": k,
                "j": [t["result"]["j"] for t in top],
                "j_mirror": js,
                "mirror_fell": [bool(x["fell"]) for x in res[1:]],
                "elliptic": res[0],
                "learned": res[1 + k],
            }
            save()
        return cur["mirror"]

    def mirror_repair(v: float, r: float, i: int, j: int) -> None:
        """When every best point falls on one side, ARS on the two-sided cost (the worse
        side, max(J at r̂, J mirrored at −r̂)) from the best point; its best joins the
        candidates and the choice is made again. Resumable per iteration."""
        cur = state["current"]
        m = cur.get("mirror")
        n_top = len(cur.get("top") or [])  # the ARS points lead the candidates (≤ 3)
        if m is None or config.mirror_repair < 1 or m.get("repair", {}).get("done"):
            return
        falls = [t["result"]["fell"] or f for t, f in zip(m["candidates"], m["mirror_fell"])]
        if not all(falls[:n_top]):
            return
        rep = m.setdefault("repair", {"iterations": 0, "rollouts": 0, "best": None})
        ell = (m["elliptic"], cur["elliptic"])  # at −r̂, at r̂

        def two_sided(points: Sequence[np.ndarray]) -> list[float]:
            jobs = []
            for p in points:
                w = weights_from_theta(p)
                jobs += [(w.tolist(), v, r, spec_d, meta), (mirror_weights(w).tolist(), v, -r, spec_d, meta)]
            res = pool.map(jobs)
            state["rollouts"] += len(jobs)
            cur["rollouts"] = cur.get("rollouts", 0) + len(jobs)
            rep["rollouts"] += len(jobs)
            costs = []
            for p, a, b in zip(points, res[0::2], res[1::2]):
                a["j"], b["j"] = cost_against(a, ell[1], config.spec), cost_against(b, ell[0], config.spec)
                worse = max(a["j"], b["j"])
                fell = bool(a["fell"] or b["fell"])
                best = rep["best"]
                if best is None or (fell, worse) < (best["fell"], max(best["j"], best["j_mirror"])):
                    rep["best"] = {"theta": np.asarray(p).tolist(), "result": a, "mirrored": b,
                                   "j": a["j"], "j_mirror": b["j"], "fell": fell}
                costs.append(worse)
            return costs

        if "ars" in rep:
            opt = ARS.from_dict(rep["ars"])
        else:
            start = np.asarray(m["candidates"][0]["theta"])
            opt = ARS(config.ars, start, two_sided([start])[0])
        while opt.iteration < config.mirror_repair:
            rng = np.random.default_rng([config.seed, i, j, 1000 + opt.iteration])
            opt.step(two_sided, rng)
            rep["ars"] = opt.to_dict()
            rep["iterations"] = opt.iteration
            save()
        best = rep["best"]
        m["candidates"].append({"theta": best["theta"], "result": best["result"]})
        m["j"].append(best["j"])
        m["j_mirror"].append(best["j_mirror"])
        m["mirror_fell"].append(bool(best["mirrored"]["fell"]))
        falls.append(best["fell"])
        m["chosen"] = k = mirror_safe_choice(m["j"], m["j_mirror"], falls)
        m["learned"] = best["mirrored"] if k == len(m["j"]) - 1 else m["learned"]
        rep["done"] = True
        save()

    try:
        for n_cell, (i, j) in enumerate(order):
            key = cell_key(i, j)
            if state["cells"].get(key, {}).get("status") == "done":
                continue
            v, r = float(GRID_V[i]), float(GRID_R[j])
            is_seed = any(abs(v - sv) < 0.01 and abs(r - sr) < 0.01 for sv, sr in SEED_CELLS)
            n_iter = config.iterations * (config.seed_factor if is_seed else 1)
            cur = state.get("current")
            t_cell = time.perf_counter()
            if cur is None or cur.get("cell") != key:
                # start candidates: learned neighbours and the unit weights; plus the elliptic
                names, points = ["elliptic", "unit"], [None, np.zeros(N_THETA)]
                if not np.allclose(base_lib.weights[i, j], 1.0):
                    # a learned base library (refining it): its own weights for this cell
                    names.append("base")
                    points.append(theta_from_weights(base_lib.weights[i, j]))
                n_max = len(points) + 2
                for ni, nj in ((i, j - 1), (i - 1, j), (i + 1, j), (i, j + 1)):
                    rec = state["cells"].get(cell_key(ni, nj))
                    if rec and rec.get("status") == "done" and len(points) < n_max:
                        names.append(f"cell {cell_key(ni, nj)}")
                        points.append(np.asarray(rec["theta"]))
                state["current"] = cur = {"cell": key, "rollouts": 0, "seconds": 0.0}
                res = evaluate(points, v, r)
                k = 1 + int(np.argmin([x["j"] for x in res[1:]]))
                opt = ARS(config.ars, points[k], res[k]["j"])
                cur.update(
                    {
                        "elliptic": res[0],
                        "start": res[k],
                        "warm_start": names[k],
                        "start_candidates": names[1:],
                        "start_theta": np.asarray(points[k]).tolist(),
                        "unit": res[1],
                        "ars": opt.to_dict(),
                    }
                )
                save()
            else:
                opt = ARS.from_dict(cur["ars"])
            seconds_before = float(cur.get("seconds", 0.0))
            if progress:
                progress(
                    "cell_start",
                    {
                        "cell": key,
                        "v": v,
                        "r": r,
                        "index": n_cell,
                        "total": len(order),
                        "iterations": n_iter,
                        "done_iterations": opt.iteration,
                    },
                )
            while opt.iteration < n_iter:
                if stop_after is not None and iters_done_here >= stop_after:
                    return state
                rng = np.random.default_rng([config.seed, i, j, opt.iteration])
                rec = opt.step(lambda pts, v=v, r=r: [x["j"] for x in evaluate(pts, v, r)], rng)
                iters_done_here += 1
                cur["ars"] = opt.to_dict()
                cur["seconds"] = seconds_before + time.perf_counter() - t_cell
                save()
                if progress:
                    progress("iteration", {"cell": key, **rec})
            final, theta, j_best = cur["best"], opt.best_theta, opt.best_j
            mirror = mirror_check(v, r)
            mirror_repair(v, r, i, j)
            if mirror is not None:
                chosen = mirror["candidates"][mirror["chosen"]]
                final, theta = chosen["result"], np.asarray(chosen["theta"])
                j_best = float(final["j"])
            cur["seconds"] = seconds_before + time.perf_counter() - t_cell
            state["cells"][key] = {
                "status": "done",
                "v": v,
                "r": r,
                "theta": theta.tolist(),
                "weights": weights_from_theta(theta).tolist(),
                "j_start": cur["start"]["j"],
                "j_best": j_best,
                "j_ars_best": opt.best_j,
                "mirror": mirror,
                "learned": final,
                "elliptic": cur["elliptic"],
                "unit": cur["unit"],
                "start": cur["start"],
                "warm_start": cur["warm_start"],
                "start_candidates": cur.get("start_candidates"),
                "iterations": opt.iteration,
                "history": opt.history,
                "rollouts": cur["rollouts"],
                "seconds": cur["seconds"],
            }
            state["current"] = None
            build_library(base_lib, state["cells"], cfg_dict).save(out)
            save()
            if progress:
                progress("cell_done", {"cell": key, **state["cells"][key]})
    finally:
        if own_pool:
            pool.close()
    return state


# -- schedules: passes that refine the previous pass's library -------------------------------
@dataclass(frozen=True)
class Pass:
    """One pass of a schedule: ``iterations`` per cell and the cost's pitch weight and speed
    wall (:class:`RolloutSpec` ``pitch_weight_rel``, ``speed_wall``, ``wall_penalty``)."""

    iterations: int
    pitch_weight: float = 1.0
    speed_wall: float = 0.20
    wall_penalty: float = 0.0

    def __post_init__(self) -> None:
        if not (isinstance(self.iterations, int) and self.iterations >= 1):
            raise ValueError(f"a pass needs at least 1 iteration per cell, got {self.iterations}")

    def config(self, base: LearnConfig) -> LearnConfig:
        spec = replace(
            base.spec,
            pitch_weight_rel=self.pitch_weight,
            speed_wall=self.speed_wall,
            wall_penalty=self.wall_penalty,
        )
        return replace(base, iterations=self.iterations, spec=spec)


#: ``single``: one pass from the unit weights, the learner that made the shipped
#: ``models/gait/learned.json``. ``refine``: five passes (docs/gaitlearn.md): after the first, each
#: pass starts every cell from the previous pass's weights (the ``base`` start candidate), a
#: second pass with the same cost, then three that weigh pitch more and more, the last two
#: with a speed wall that brings the slow full-speed turns inside the 25 % the library is
#: judged by.
SCHEDULES: dict[str, tuple[Pass, ...]] = {
    "single": (Pass(12),),
    "refine": (
        Pass(12),
        Pass(6),
        Pass(6, pitch_weight=2.5),
        Pass(6, pitch_weight=4.0, speed_wall=0.22, wall_penalty=100.0),
        Pass(6, pitch_weight=6.0, speed_wall=0.22, wall_penalty=100.0),
    ),
}


def pass_path(out: Path, k: int, n: int) -> Path:
    """Library file of pass ``k`` (0-based) of ``n``: the last pass writes ``out`` itself."""
    return out if k == n - 1 else out.with_name(f"{out.stem}.pass{k + 1}{out.suffix}")


def learn_schedule(
    out: str | Path,
    passes: Sequence[Pass],
    cells: Sequence[tuple[int, int]] | None = None,
    config: LearnConfig | None = None,
    pool: LocalPool | RayPool | None = None,
    base: str | Path = UNIT_LIBRARY,
    progress: ProgressFn | None = None,
    restart: bool = False,
) -> list[dict]:
    """Run ``passes`` in order, each learning from the library the one before wrote.

    Every pass is a :func:`learn_library` run with its own checkpoint, so a killed schedule
    started again resumes in the pass it was in (finished passes are skipped without a
    rollout). Returns the passes' checkpoint dicts.
    """
    if not passes:
        raise ValueError("a schedule needs at least one pass")
    out = Path(out)
    config = config or LearnConfig()
    own_pool = pool is None
    pool = pool or LocalPool()
    states, prev = [], Path(base)
    try:
        for k, ps in enumerate(passes):
            path = pass_path(out, k, len(passes))
            if progress:
                progress("pass_start", {"pass": k + 1, "passes": len(passes), "out": str(path)})
            st = learn_library(path, cells, ps.config(config), pool, prev, progress, restart)
            states.append(st)
            prev = path
    finally:
        if own_pool:
            pool.close()
    return states
