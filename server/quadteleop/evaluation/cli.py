"""CLI: ``quadteleop eval``, ``bench eval-paper`` and ``bench eval-smoother-sweep`` (thin wrappers)."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time

_DEFAULT_SOURCES = "raw,learned,smoother,expert"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eval", help="stability evaluation of command sources in the simulator")
    p.add_argument(
        "--suite",
        default="paper",
        choices=("paper", "random", "tiny"),
        help="paper: the three manoeuvres at several amplitudes and rates; "
        "random: novice sequences from --seed; tiny: two short cases",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the random suite")
    p.add_argument(
        "--sources",
        default=_DEFAULT_SOURCES,
        help="comma-separated: raw, learned, smoother, lowpass, expert",
    )
    p.add_argument(
        "--model",
        default=None,
        help="learned filter: model path or name (default: models/filter/default.pt)",
    )
    p.add_argument("--gait", default=None, help="gait library (default: learned if shipped)")
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    p.add_argument("--cases", default=None, help="regular expression: run only matching cases")
    p.add_argument(
        "--friction",
        type=float,
        default=None,
        help="sensitivity study: foot/ground friction (default: the simulator's 0.6)",
    )
    p.add_argument(
        "--torque-limit",
        type=float,
        default=None,
        help="sensitivity study: motor torque limit, N m (default: the simulator's 7)",
    )
    p.add_argument(
        "--kp",
        type=float,
        default=None,
        help="sensitivity study: motor PD stiffness, N m/rad (default: 60)",
    )
    p.add_argument(
        "--expert-style",
        default=None,
        metavar="FIELD=VALUE,...",
        help="study of the expert: replace scripted-expert style fields, e.g. "
        "r_ramp_s=0.5,dip_s=0.6,dip_depth=0.6 (default: the shipped style)",
    )
    p.add_argument(
        "--smoother-scale",
        type=float,
        default=1.0,
        help="multiply the smoother's rate limits (default 1: RateLimiter's defaults)",
    )
    p.add_argument("--out", default=None, help="write report.md, results.json and PNGs here")
    p.add_argument("--json", action="store_true", help="print the results JSON to stdout")
    p.set_defaults(handler=_eval)


def register_bench(sub: argparse._SubParsersAction) -> None:
    b = sub.add_parser("eval-paper", help="wall time of the paper evaluation suite (≤ 300 s)")
    b.add_argument("--sources", default=_DEFAULT_SOURCES)
    b.add_argument("--model", default=None)
    b.add_argument("--workers", type=int, default=None)
    b.add_argument("--budget", type=float, default=300.0, help="wall-time budget (s)")
    b.add_argument("--json", action="store_true")
    b.set_defaults(handler=_bench)
    w = sub.add_parser(
        "eval-smoother-sweep",
        help="learned filter against the smoother at several rate limits (paper suite)",
    )
    w.add_argument("--scales", default="1,0.7,0.5,0.35,0.25",
                   help="comma-separated multipliers of the smoother's rate limits")
    w.add_argument("--workers", type=int, default=None)
    w.add_argument("--json", action="store_true")
    w.set_defaults(handler=_bench_sweep)
    x = sub.add_parser(
        "eval-expert-sweep",
        help="the scripted expert at several styles against the default smoother (paper suite)",
    )
    x.add_argument("--styles", default=None,
                   help="';'-separated styles, each FIELD=NUMBER,... or 'default' "
                        "(default: evaluation.sweep.DEFAULT_EXPERT_STYLES)")
    x.add_argument("--workers", type=int, default=None)
    x.add_argument("--json", action="store_true")
    x.set_defaults(handler=_bench_expert_sweep)


def _progress(done: int, total: int) -> None:
    print(f"\r{done}/{total} runs", end="" if done < total else "\n", file=sys.stderr, flush=True)


def _sources(text: str) -> list[str]:
    return [s.strip() for s in text.split(",") if s.strip()]


def _expert_style(text: str | None) -> dict | None:
    from .sweep import parse_style

    return parse_style(text) if text else None


def _sim_options(args: argparse.Namespace) -> dict:
    opts = {"friction": args.friction, "torque_limit": args.torque_limit, "kp": args.kp}
    return {k: v for k, v in opts.items() if v is not None}


def _eval(args: argparse.Namespace) -> int:
    from .report import check_claims, claims_markdown, summarise, to_json, write_report
    from .runner import run_suite

    results = run_suite(
        args.suite,
        _sources(args.sources),
        model=args.model,
        seed=args.seed,
        workers=args.workers,
        progress=_progress,
        gait=args.gait,
        sim=_sim_options(args),
        cases=args.cases,
        expert_style=_expert_style(args.expert_style),
        smoother_scale=args.smoother_scale,
    )
    command = (
        "quadteleop " + " ".join(shlex.quote(a) for a in sys.argv[1:])
        if sys.argv and sys.argv[0].endswith("quadteleop")
        else None
    )
    if args.out:
        paths = write_report(results, args.out, command=command)
        print(
            f"wrote {paths['report']}, {paths['json']} and {len(paths['figures'])} figures",
            file=sys.stderr,
        )
    if args.json:
        print(json.dumps(to_json(results), default=float))
    else:
        print(summarise(results).markdown())
        print()
        print(claims_markdown(check_claims(results)))
        print(
            f"\n{results['meta']['runs']} runs in {results['meta']['wall_s']:.0f} s "
            f"on {results['meta']['workers']} workers",
            file=sys.stderr,
        )
    return 0


def _bench(args: argparse.Namespace) -> int:
    from .runner import default_workers, run_suite

    t0 = time.perf_counter()
    results = run_suite(
        "paper", _sources(args.sources), model=args.model, workers=args.workers, progress=_progress
    )
    wall = time.perf_counter() - t0
    out = {
        "suite": "paper",
        "runs": results["meta"]["runs"],
        "workers": args.workers or default_workers(),
        "wall_s": wall,
        "budget_s": args.budget,
        "within_budget": wall <= args.budget,
        "mean_run_wall_s": sum(x["metrics"]["wall_s"] for x in results["runs"])
        / max(1, len(results["runs"])),
    }
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:>16}: {v:.2f}" if isinstance(v, float) else f"{k:>16}: {v}")
    return 0 if out["within_budget"] else 1


def _bench_sweep(args: argparse.Namespace) -> int:
    from .sweep import smoother_sweep, sweep_markdown

    try:
        scales = [float(x) for x in args.scales.split(",") if x.strip()]
    except ValueError:
        raise ValueError(f"--scales wants comma-separated numbers, got {args.scales!r}") from None
    out = smoother_sweep(scales, workers=args.workers, progress=_progress)
    print(json.dumps(out) if args.json else sweep_markdown(out))
    return 0


def _bench_expert_sweep(args: argparse.Namespace) -> int:
    from .sweep import (
        DEFAULT_EXPERT_STYLES,
        expert_style_sweep,
        expert_sweep_markdown,
        parse_styles,
    )

    styles = parse_styles(args.styles) if args.styles else DEFAULT_EXPERT_STYLES
    out = expert_style_sweep(styles, workers=args.workers, progress=_progress)
    print(json.dumps(out) if args.json else expert_sweep_markdown(out))
    return 0
