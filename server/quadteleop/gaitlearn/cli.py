"""CLI: ``learn-gaits``, ``gait-compare`` and ``bench learn-gaits``."""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import sys
from pathlib import Path

DEFAULT_OUT = "models/gait/learned.json"


def _learn_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--cells",
        default="all",
        help="'all' (the 50 cells with r̂ > 0, mirrored to r̂ < 0) or v:r pairs, "
        "comma-separated, e.g. 0.556:0.111,1:0.333",
    )
    p.add_argument(
        "--iterations",
        type=int,
        default=None,
        help="ARS iterations per cell in the first pass (seed cells: 3x); default 12",
    )
    p.add_argument("--workers", type=int, default=None, help="rollout processes (default: cores)")
    p.add_argument(
        "--ray",
        nargs="?",
        const="",
        default=None,
        metavar="ADDRESS",
        help="run rollouts on Ray: a local instance, or the cluster at ADDRESS",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--objective",
        choices=("relative", "tilt", "paper"),
        default="relative",
        help="relative (default): energy and roll and pitch amplitude, each against the "
        "elliptic gait in the same cell, 2.5 s counted; tilt: the previous cost (tilt "
        "terms ×500, pitch weight 0.2, tilt about the mean, 1.2 s counted); paper: "
        "Σ E + 0.1|φ| + 0.05|ψ| as printed (all keep the speed and fall guards)",
    )
    p.add_argument(
        "--speed-wall-penalty",
        type=float,
        default=None,
        metavar="P",
        help="add P per counted step and unit of speed error past 20 %% (default 0: off; "
        "100 keeps every cell within 20 %% of the command, at a price in rocking)",
    )
    p.add_argument(
        "--base",
        default=None,
        help="library giving the gains and untouched cells, and each cell's first start "
        "candidate when it is a learned one (default models/gait/unit.json)",
    )
    p.add_argument(
        "--schedule",
        choices=("single", "refine"),
        default="single",
        help="single (default): one pass, as made models/gait/learned.json; refine: five "
        "passes, each refining the one before, the later ones weighing pitch more "
        "(docs/gaitlearn.md)",
    )
    p.add_argument(
        "--no-mirror-check",
        action="store_true",
        help="ship each cell's best point without walking it mirrored at -r",
    )
    p.add_argument(
        "--mirror-repair",
        type=int,
        default=8,
        metavar="N",
        help="ARS iterations on the two-sided cost at a cell whose best points all fall "
        "mirrored (default 8; 0: none)",
    )


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("learn-gaits", help="learn the trajectory library with ARS (resumable)")
    _learn_args(p)
    p.add_argument("--out", default=DEFAULT_OUT, help="library file to write (atomically)")
    p.add_argument("--report", default=None, help="report directory (default: <out dir>/report)")
    p.add_argument("--restart", action="store_true", help="ignore an existing checkpoint")
    p.add_argument(
        "--no-eval",
        action="store_true",
        help="skip the 5 s learned-vs-elliptic walks and the plot in the report",
    )
    p.set_defaults(handler=_learn)

    c = sub.add_parser(
        "gait-compare", help="learned library vs elliptic at every cell, 5 s run_walk each"
    )
    c.add_argument(
        "--library",
        default="learned",
        help="learned (the shipped models/gait/learned.json), bezier or a PATH",
    )
    c.add_argument("--seconds", type=float, default=5.0)
    c.add_argument("--workers", type=int, default=None)
    c.add_argument("--out-dir", default=None, help="also write compare.{md,csv,json} here")
    c.add_argument("--json", action="store_true", help="print the summary as JSON")
    c.set_defaults(handler=_compare)


def register_bench(sub: argparse._SubParsersAction) -> None:
    b = sub.add_parser("learn-gaits", help="time learning (rollouts/s, time per cell)")
    _learn_args(b)
    b.add_argument("--out", default=None, help="library path (default: a temporary directory)")
    b.set_defaults(handler=_bench)


def _make(args: argparse.Namespace):
    from quadteleop.gaitlearn.learn import SCHEDULES, LearnConfig, LocalPool, RayPool, parse_cells
    from quadteleop.gaitlearn.objective import PAPER_SPEC, TILT_SPEC, RolloutSpec

    specs = {"paper": PAPER_SPEC, "tilt": TILT_SPEC, "relative": RolloutSpec()}
    spec = specs[args.objective]
    passes = list(SCHEDULES[args.schedule])
    if args.iterations is not None:  # Pass checks the value
        passes[0] = dataclasses.replace(passes[0], iterations=args.iterations)
    if args.speed_wall_penalty is not None:  # RolloutSpec checks the value
        if len(passes) > 1:
            raise SystemExit(
                "learn-gaits: --speed-wall-penalty sets a single pass's cost; "
                "use it with --schedule single (the refine schedule sets its own)"
            )
        passes[0] = dataclasses.replace(passes[0], wall_penalty=args.speed_wall_penalty)
    if args.objective != "relative" and len(passes) > 1:
        raise SystemExit("learn-gaits: --objective tilt|paper needs --schedule single")
    config = LearnConfig(  # LearnConfig checks --mirror-repair
        seed=args.seed,
        spec=spec,
        mirror_check=not args.no_mirror_check,
        mirror_repair=args.mirror_repair,
    )
    if args.ray is not None:
        pool = RayPool(args.workers, args.ray or None)
    else:
        pool = LocalPool(args.workers)
    return parse_cells(args.cells), config, passes, pool


def _progress():
    from tqdm import tqdm

    bars: dict = {}
    label = {"pass": ""}

    def cb(event: str, info: dict) -> None:
        if event == "pass_start":  # a new overall bar per pass of a schedule
            for b in bars.values():
                b.close()
            bars.clear()
            label["pass"] = f"pass {info['pass']}/{info['passes']} " if info["passes"] > 1 else ""
        elif event == "cell_start":
            if "all" not in bars:
                bars["all"] = tqdm(
                    total=info["total"],
                    desc=label["pass"] + "cells",
                    position=0,
                    file=sys.stderr,
                    dynamic_ncols=True,
                )
                bars["all"].update(info["index"])
            if "cell" in bars:
                bars["cell"].close()
            bars["cell"] = tqdm(
                total=info["iterations"],
                initial=info["done_iterations"],
                desc=f"cell v={info['v']:+.2f} r={info['r']:+.2f}",
                position=1,
                leave=False,
                file=sys.stderr,
                dynamic_ncols=True,
            )
        elif event == "iteration":
            bars["cell"].update(1)
            bars["cell"].set_postfix(J=f"{info['best_j']:.1f}")
        elif event == "cell_done":
            bars["all"].update(1)
            bars["all"].set_postfix(J=f"{info['j_start']:.0f}->{info['j_best']:.0f}")

    def close() -> None:
        for b in bars.values():
            b.close()

    return cb, close


def _run(args: argparse.Namespace, out: Path) -> list[dict]:
    """Run the schedule; return every pass's checkpoint dict."""
    from quadteleop.gait.controller import UNIT_LIBRARY
    from quadteleop.gaitlearn.learn import learn_schedule

    cells, config, passes, pool = _make(args)
    cb, close = _progress()
    try:
        states = learn_schedule(
            out,
            passes,
            cells,
            config,
            pool=pool,
            base=args.base or UNIT_LIBRARY,
            progress=cb,
            restart=getattr(args, "restart", False),
        )
    finally:
        close()
        pool.close()
    return states


def _learn(args: argparse.Namespace) -> int:
    from quadteleop.gaitlearn.compare import compare_library, write_comparison
    from quadteleop.gaitlearn.report import plot_roll_pitch, write_report

    out = Path(args.out)
    states = _run(args, out)
    state = states[-1]
    report = Path(args.report) if args.report else out.parent / "report"
    command = "quadteleop " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    evaluation = None
    if not args.no_eval:
        cells = [(c["v"], c["r"]) for c in state["cells"].values() if c.get("status") == "done"]
        evaluation, summary = compare_library(out, cells=cells, workers=args.workers, progress=True)
        write_comparison(evaluation, summary, report, stem="learned_cells_walk5")
        plot_roll_pitch(out, report / "fig5_roll_pitch.png")
    for p in write_report(state, report, evaluation, command, passes=states):
        print(p)
    return 0


def _compare(args: argparse.Namespace) -> int:
    from quadteleop.gaitlearn.compare import compare_library, format_markdown, write_comparison

    rows, summary = compare_library(args.library, args.seconds, args.workers, progress=True)
    if args.json:
        print(json.dumps(summary))
    else:
        print(format_markdown(rows, summary))
    if args.out_dir:
        write_comparison(rows, summary, args.out_dir)
    ok = (
        summary["roll_target_met"]
        and summary["pitch_target_met"]
        and summary["no_falls"]
        and summary["speed_target_met"]
    )
    return 0 if ok else 1


def _bench(args: argparse.Namespace) -> int:
    import tempfile

    from quadteleop.gaitlearn.report import schedule_timing

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.out) if args.out else Path(tmp) / "learned.json"
        args.restart = True
        states = _run(args, out)
    t = schedule_timing(states)
    t["pool"] = "ray" if args.ray is not None else "local"
    print(json.dumps(t))
    return 0
