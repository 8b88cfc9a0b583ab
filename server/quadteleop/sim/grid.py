"""Walk every cell of the trajectory-library grid and tabulate the results."""

from __future__ import annotations

import multiprocessing as mp
import sys
from collections.abc import Iterable

from quadteleop.fileio import default_workers
from quadteleop.gait.library import GRID_R, GRID_V

_backend = None
_controllers: dict = {}


def _init_worker() -> None:
    global _backend
    from quadteleop.sim.backend import PybulletBackend

    _backend = PybulletBackend()


def _run_cell(job: tuple[str, float, float, float]) -> dict:
    from quadteleop.gait.controller import GaitController
    from quadteleop.sim.walk import run_walk

    gait, v, r, seconds = job
    if gait not in _controllers:
        _controllers[gait] = GaitController(gait)
    out = run_walk(v, r, seconds, backend=_backend, controller=_controllers[gait])
    out["gait"] = gait
    return out


def run_grid(
    gaits: Iterable[str],
    seconds: float = 5.0,
    cells: Iterable[tuple[float, float]] | None = None,
    workers: int | None = None,
    progress: bool = False,
) -> list[dict]:
    """Run :func:`~quadteleop.sim.walk.run_walk` on every (gait, cell); results in job order."""
    cells = list(cells) if cells is not None else [(float(v), float(r)) for v in GRID_V for r in GRID_R]
    jobs = [(g, v, r, seconds) for g in gaits for v, r in cells]
    workers = workers or default_workers()
    results: list[dict] = []
    ctx = mp.get_context("fork")
    with ctx.Pool(workers, initializer=_init_worker) as pool:
        for k, res in enumerate(pool.imap(_run_cell, jobs, chunksize=1)):
            results.append(res)
            if progress:
                print(f"\r{k + 1}/{len(jobs)} walks", end="", file=sys.stderr, flush=True)
    if progress:
        print(file=sys.stderr)
    return results


def format_table(results: list[dict], gaits: list[str]) -> str:
    """Markdown table: one row per cell, measured speed / yaw rate / roll / pitch / fell per gait."""
    by_cell: dict[tuple[float, float], dict[str, dict]] = {}
    for res in results:
        c = res["commanded"]
        by_cell.setdefault((c["v"], c["r"]), {})[res["gait"]] = res
    head = "| v̂ | r̂ | v cmd (m/s) | yaw cmd (rad/s) |"
    sep = "|---:|---:|---:|---:|"
    for g in gaits:
        head += f" {g} v | {g} yaw | {g} roll amp | {g} pitch amp | {g} fell |"
        sep += "---:|---:|---:|---:|:---:|"
    lines = [head, sep]
    for (v, r), per in sorted(by_cell.items()):
        any_res = next(iter(per.values()))
        c = any_res["commanded"]
        row = f"| {v:+.2f} | {r:+.2f} | {c['speed_mps']:+.3f} | {c['yaw_rate']:+.3f} |"
        for g in gaits:
            res = per.get(g)
            if res is None:
                row += " | | | | |"
                continue
            m = res["measured"]
            row += (f" {m['forward_speed']:+.3f} | {m['yaw_rate']:+.3f} | {m['roll_amplitude']:.3f} |"
                    f" {m['pitch_amplitude']:.3f} | {'**yes**' if res['fell'] else 'no'} |")
        lines.append(row)
    # summary
    lines.append("")
    for g in gaits:
        rs = [x for x in results if x["gait"] == g]
        falls = [x for x in rs if x["fell"]]
        inner = [x for x in rs if abs(x["commanded"]["v"]) <= 0.8 + 1e-9]
        lines.append(
            f"- {g}: {len(falls)} falls in {len(rs)} cells; "
            f"{sum(x['fell'] for x in inner)} falls with |v̂| ≤ 0.8"
        )
    return "\n".join(lines)
