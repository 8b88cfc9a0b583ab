"""The shipped-vs-elliptic table: every cell walked 5 s by ``run_walk`` (the code path of
``quadteleop walk --json``), the learned library against the elliptic baseline.

Per cell: roll and pitch amplitude (rad, half peak-to-peak over the steady window) of both
gaits and their reduction ``1 − learned / elliptic``; the learned gait's measured forward
speed against the command; falls. Summary: median reductions over the cells, falls, the worst
speed error, and whether each "must show" threshold is met.

Example::

    >>> rows, summary = compare_library("models/gait/learned.json", workers=2)
    >>> summary["median_roll_reduction"]
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from quadteleop.gait.library import GRID_R, GRID_V

ROLL_TARGET = 0.50
PITCH_TARGET = 0.66
SPEED_TOLERANCE = 0.25


def compare_library(
    library: str | Path,
    seconds: float = 5.0,
    workers: int | None = None,
    cells: list[tuple[float, float]] | None = None,
    progress: bool = False,
) -> tuple[list[dict], dict]:
    """Walk ``cells`` (default all 100) with the library and the elliptic gait."""
    from quadteleop.sim.grid import run_grid

    lib = str(library)
    cells = cells or [(float(v), float(r)) for v in GRID_V for r in GRID_R]
    results = run_grid(["elliptic", lib], seconds, cells=cells, workers=workers, progress=progress)
    by = {(x["commanded"]["v"], x["commanded"]["r"], x["gait"]): x for x in results}
    rows = []
    for v, r in cells:
        e, g = by[(v, r, "elliptic")], by[(v, r, lib)]
        me, mg = e["measured"], g["measured"]
        cmd = g["commanded"]["speed_mps"]
        row = {
            "v": v,
            "r": r,
            "speed_cmd": cmd,
            "elliptic_roll": me["roll_amplitude"],
            "learned_roll": mg["roll_amplitude"],
            "elliptic_pitch": me["pitch_amplitude"],
            "learned_pitch": mg["pitch_amplitude"],
            "elliptic_speed": me["forward_speed"],
            "learned_speed": mg["forward_speed"],
            "learned_yaw_rate": mg["yaw_rate"],
            "yaw_rate_cmd": g["commanded"]["yaw_rate"],
            "elliptic_energy": me["energy"],
            "learned_energy": mg["energy"],
            "elliptic_fell": e["fell"],
            "learned_fell": g["fell"],
        }
        row["roll_reduction"] = 1.0 - row["learned_roll"] / row["elliptic_roll"]
        row["pitch_reduction"] = 1.0 - row["learned_pitch"] / row["elliptic_pitch"]
        row["speed_error"] = (row["learned_speed"] - cmd) / abs(cmd)
        rows.append(row)
    return rows, summarise(rows, seconds, lib)


def summarise(rows: list[dict], seconds: float = 5.0, library: str = "") -> dict:
    rr = np.array([x["roll_reduction"] for x in rows])
    pr = np.array([x["pitch_reduction"] for x in rows])
    se = np.array([abs(x["speed_error"]) for x in rows])
    falls = int(sum(x["learned_fell"] for x in rows))
    s = {
        "library": library,
        "cells": len(rows),
        "seconds": seconds,
        "median_roll_reduction": float(np.nanmedian(rr)),
        "median_pitch_reduction": float(np.nanmedian(pr)),
        "learned_falls": falls,
        "elliptic_falls": int(sum(x["elliptic_fell"] for x in rows)),
        "max_speed_error": float(np.nanmax(se)),
        "cells_outside_speed_tolerance": int(np.sum(~(se <= SPEED_TOLERANCE))),
        "median_learned_roll": float(np.nanmedian([x["learned_roll"] for x in rows])),
        "median_elliptic_roll": float(np.nanmedian([x["elliptic_roll"] for x in rows])),
        "median_learned_pitch": float(np.nanmedian([x["learned_pitch"] for x in rows])),
        "median_elliptic_pitch": float(np.nanmedian([x["elliptic_pitch"] for x in rows])),
    }
    s["roll_target_met"] = s["median_roll_reduction"] >= ROLL_TARGET
    s["pitch_target_met"] = s["median_pitch_reduction"] >= PITCH_TARGET
    s["no_falls"] = falls == 0
    s["speed_target_met"] = s["cells_outside_speed_tolerance"] == 0
    return s


def format_markdown(rows: list[dict], summary: dict) -> str:
    """Markdown table and summary of :func:`compare_library`."""
    s = summary
    ok = lambda b: "**met**" if b else "**NOT met**"  # noqa: E731
    lines = [
        f"# Learned library vs elliptic gait, {s['seconds']:.0f} s walks (`run_walk`)",
        "",
        f"Library `{s['library']}`, {s['cells']} cells.",
        "",
        f"- median roll-amplitude reduction: {100 * s['median_roll_reduction']:.1f} % "
        f"(target ≥ {100 * ROLL_TARGET:.0f} %: {ok(s['roll_target_met'])}); median roll "
        f"{s['median_learned_roll']:.4f} rad vs elliptic {s['median_elliptic_roll']:.4f} rad",
        f"- median pitch-amplitude reduction: {100 * s['median_pitch_reduction']:.1f} % "
        f"(target ≥ {100 * PITCH_TARGET:.0f} %: {ok(s['pitch_target_met'])}); median pitch "
        f"{s['median_learned_pitch']:.4f} rad vs elliptic {s['median_elliptic_pitch']:.4f} rad",
        f"- falls: learned {s['learned_falls']}, elliptic {s['elliptic_falls']} "
        f"({ok(s['no_falls'])})",
        f"- speed within ±{100 * SPEED_TOLERANCE:.0f} % of the command: "
        f"{s['cells'] - s['cells_outside_speed_tolerance']}/{s['cells']} cells, worst "
        f"{100 * s['max_speed_error']:.1f} % ({ok(s['speed_target_met'])})",
        "",
        "| v̂ | r̂ | v cmd (m/s) | roll ell. | roll learned | Δroll | pitch ell. | "
        "pitch learned | Δpitch | v learned (m/s) | v err | fell |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|:---:|",
    ]
    for x in rows:
        lines.append(
            f"| {x['v']:+.3f} | {x['r']:+.3f} | {x['speed_cmd']:+.3f} | {x['elliptic_roll']:.4f} "
            f"| {x['learned_roll']:.4f} | {100 * x['roll_reduction']:+.0f} % "
            f"| {x['elliptic_pitch']:.4f} | {x['learned_pitch']:.4f} "
            f"| {100 * x['pitch_reduction']:+.0f} % | {x['learned_speed']:+.3f} "
            f"| {100 * x['speed_error']:+.0f} % | {'**yes**' if x['learned_fell'] else 'no'} |"
        )
    return "\n".join(lines) + "\n"


def write_comparison(
    rows: list[dict], summary: dict, out_dir: str | Path, stem: str = "compare"
) -> list[Path]:
    """``<stem>.md``, ``<stem>.csv`` and ``<stem>.json`` in ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    md = out_dir / f"{stem}.md"
    md.write_text(format_markdown(rows, summary), encoding="utf-8")
    cs = out_dir / f"{stem}.csv"
    with cs.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)
    js = out_dir / f"{stem}.json"
    js.write_text(json.dumps({"summary": summary, "rows": rows}, indent=1), encoding="utf-8")
    return [md, cs, js]
