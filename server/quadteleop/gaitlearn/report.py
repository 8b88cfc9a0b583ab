"""The report of a learning run: per-cell CSV and Markdown, timing, and the Fig. 5 plot.

* ``cells.csv`` / ``cells.md``: per learned cell, the rollout objective J of the elliptic
  gait, of the start point and of the learned weights (and the paper's J), the rollout's roll
  and pitch amplitude and speed (learned vs elliptic), and, when a 5 s evaluation was run
  (:mod:`quadteleop.gaitlearn.compare`), the 5 s ``run_walk`` figures;
* ``timing.json``: wall time, rollouts, rollouts per second, time per cell;
* ``fig5_roll_pitch.png``: roll and pitch against time over a 5 s walk, learned (green) vs
  elliptic (red), like the paper's Fig. 5.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np


def cell_rows(state: dict, evaluation: list[dict] | None = None) -> list[dict]:
    ev = {(round(x["v"], 3), round(x["r"], 3)): x for x in evaluation or []}
    rows = []
    for _key, c in sorted(state["cells"].items(), key=lambda kv: (kv[1]["v"], kv[1]["r"])):
        if c.get("status") != "done":
            continue
        le, el = c["learned"], c["elliptic"]
        row = {
            "v": c["v"],
            "r": c["r"],
            "warm_start": c["warm_start"],
            "iterations": c["iterations"],
            "rollouts": c["rollouts"],
            "seconds": round(c["seconds"], 2),
            "J_elliptic": el["j"],
            "J_unit": c["unit"]["j"],
            "J_start": c["j_start"],
            "J_learned": le["j"],
            "Jpaper_elliptic": el["j_paper"],
            "Jpaper_learned": le["j_paper"],
            "rollout_roll_elliptic": el["roll_amplitude"],
            "rollout_roll_learned": le["roll_amplitude"],
            "rollout_pitch_elliptic": el["pitch_amplitude"],
            "rollout_pitch_learned": le["pitch_amplitude"],
            "speed_cmd": le["speed_cmd"],
            "rollout_speed_learned": le["speed"],
        }
        m = c.get("mirror")
        if m:  # the shipped point's cost at −r̂ (mirrored weights) and its rank by J at r̂
            row["J_mirror"] = m["j_mirror"][m["chosen"]]
            row["mirror_rank"] = m["chosen"]
            row["mirror_repair"] = int(m.get("repair", {}).get("iterations", 0))
        e = ev.get((round(c["v"], 3), round(c["r"], 3)))
        if e is not None:
            row.update(
                {
                    "walk5_roll_elliptic": e["elliptic_roll"],
                    "walk5_roll_learned": e["learned_roll"],
                    "walk5_pitch_elliptic": e["elliptic_pitch"],
                    "walk5_pitch_learned": e["learned_pitch"],
                    "walk5_speed_learned": e["learned_speed"],
                    "walk5_fell": e["learned_fell"],
                }
            )
        rows.append(row)
    return rows


def _summed_timing(states: list[dict]) -> dict:
    """Wall time and rollouts summed over ``states``, a cell's time summed over the states
    that learned it; cells and rollout length of the last state."""
    per_cell: dict[str, float] = {}
    for st in states:
        for key, c in st["cells"].items():
            if c.get("status") == "done":
                per_cell[key] = per_cell.get(key, 0.0) + c["seconds"]
    wall = float(sum(st.get("wall_seconds", 0.0) for st in states))
    rollouts = int(sum(st.get("rollouts", 0) for st in states))
    secs = list(per_cell.values())
    last = states[-1]
    spec = last["config"]["spec"]
    return {
        "cells": sum(c.get("status") == "done" for c in last["cells"].values()),
        "wall_seconds": wall,
        "rollouts": rollouts,
        "rollouts_per_second": rollouts / wall if wall > 0 else float("nan"),
        "seconds_per_cell_mean": float(np.mean(secs)) if secs else float("nan"),
        "seconds_per_cell_max": float(np.max(secs)) if secs else float("nan"),
        "rollout_sim_seconds": spec["stand_seconds"] + spec["walk_seconds"],
    }


def timing(state: dict) -> dict:
    """Wall time, rollouts, rollouts per second and time per cell of one run."""
    return _summed_timing([state])


def schedule_timing(states: list[dict]) -> dict:
    """:func:`timing` of a whole schedule: wall time and rollouts summed over its passes, a
    cell's time summed over the passes that learned it, and each pass's own figures."""
    if len(states) == 1:
        return timing(states[0])
    return {**_summed_timing(states), "passes": [timing(st) for st in states]}


def _fmt(x) -> str:
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return f"{x:.4f}" if abs(x) < 10 else f"{x:.1f}"
    return str(x)


def write_report(
    state: dict,
    out_dir: str | Path,
    evaluation: list[dict] | None = None,
    command: str = "",
    passes: list[dict] | None = None,
) -> list[Path]:
    """cells.csv / cells.md of the (last pass's) ``state`` and timing.json; ``passes``: every
    pass's state of a schedule, whose timing is summed (:func:`schedule_timing`)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = cell_rows(state, evaluation)
    paths = []
    if rows:
        p = out_dir / "cells.csv"
        with p.open("w", newline="", encoding="utf-8") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[-1].keys()), extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)
        paths.append(p)
    t = schedule_timing(passes) if passes else timing(state)
    p = out_dir / "timing.json"
    p.write_text(json.dumps(t, indent=1), encoding="utf-8")
    paths.append(p)
    lines = ["# Gait learning run (ARS)", ""]
    if command:
        lines += [f"Command: `{command}`", ""]
    lines += [
        f"- cells learned: {t['cells']} (r̂ > 0; r̂ < 0 mirrored)",
        f"- wall time: {t['wall_seconds']:.0f} s; rollouts: {t['rollouts']} of "
        f"{t['rollout_sim_seconds']:.1f} s simulated; {t['rollouts_per_second']:.2f} rollouts/s",
        f"- time per cell: mean {t['seconds_per_cell_mean']:.1f} s, max "
        f"{t['seconds_per_cell_max']:.1f} s",
        f"- settings: `{json.dumps(state['config'])}`",
        "",
    ]
    if len(t.get("passes", [])) > 1:
        lines[-1:-1] = [
            f"- pass {k + 1}: {x['wall_seconds']:.0f} s, {x['rollouts']} rollouts"
            + (f"; settings `{json.dumps(st['config']['spec'])}`" if k else "")
            for k, (x, st) in enumerate(zip(t["passes"], passes))
        ]
        lines.insert(-1, "- the table is the last pass's")
    if rows:
        keys = list(rows[-1].keys())
        lines.append("| " + " | ".join(keys) + " |")
        lines.append("|" + "---|" * len(keys))
        for r in rows:
            lines.append("| " + " | ".join(_fmt(r.get(k, "")) for k in keys) + " |")
    p = out_dir / "cells.md"
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    paths.append(p)
    return paths


def plot_roll_pitch(
    library: str | Path,
    out_png: str | Path,
    v: float = 0.556,
    r: float = 0.111,
    seconds: float = 5.0,
) -> Path:
    """Fig. 5: roll and pitch (rad) vs time over a ``seconds`` walk, learned vs elliptic."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from quadteleop.gait.controller import GaitController
    from quadteleop.sim.backend import PybulletBackend
    from quadteleop.sim.walk import WalkTrace, run_walk

    traces = {}
    with PybulletBackend() as sim:
        for name, gait in (("elliptic", "elliptic"), ("learned", str(library))):
            tr = WalkTrace()
            run_walk(v, r, seconds, backend=sim, controller=GaitController(gait), trace=tr)
            traces[name] = tr
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.5), sharex=True)
    for ax, attr, label in ((axes[0], "roll", "roll (rad)"), (axes[1], "pitch", "pitch (rad)")):
        for name, colour in (("elliptic", "tab:red"), ("learned", "tab:green")):
            tr = traces[name]
            ax.plot(tr.t, getattr(tr, attr), color=colour, lw=1, label=name)
        ax.set_xlabel("time (s)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.suptitle(f"Roll and pitch, v̂ = {v:+.3f}, r̂ = {r:+.3f}: learned (green) vs elliptic (red)")
    fig.tight_layout()
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=120)
    plt.close(fig)
    return out_png
