"""``quadteleop filter train|apply|export`` and ``quadteleop bench filter-*``.

Heavy imports (torch, onnxruntime) happen inside the handlers.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

_REPO = Path(__file__).resolve().parents[3]
SHIPPED_PAIRS = _REPO / "recordings" / "synthetic"


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``filter`` and its sub-commands."""
    p = subparsers.add_parser("filter", help="learned command filter: train, apply, export")
    sub = p.add_subparsers(dest="filter_command", metavar="ACTION")
    sub.required = True

    t = sub.add_parser("train", help="train a filter on novice/expert pair CSVs")
    t.add_argument("--pairs", nargs="+", required=True, help="pair CSV files and/or folders")
    t.add_argument("--out", required=True, help="model file to write (.pt); card -> .pt.json")
    t.add_argument("--arch", default="proposed", choices=["proposed", "dense", "cnn", "linear"])
    t.add_argument("--dropout", type=float, help="dropout (default: 0.1 proposed, 0.5 baselines)")
    t.add_argument("--epochs", type=int, default=100, help="maximum epochs (default 100)")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--patience", type=int, default=20, help="early-stopping patience (epochs)")
    t.add_argument("--lr", type=float, default=1e-3)
    t.add_argument("--onnx", action="store_true", help="also export <out>.onnx")
    t.set_defaults(handler=_train)

    a = sub.add_parser("apply", help="filter a command CSV (t,v,r) causally")
    a.add_argument(
        "--model",
        required=True,
        help="model (.pt or .onnx) or a name: default, off, lowpass[:TAU_S], ratelimit",
    )
    a.add_argument("input", help="command CSV in (t,v,r)")
    a.add_argument("-o", "--output", required=True, help="command CSV out (same rows and t)")
    a.add_argument("--backend", default="auto", choices=["auto", "onnx", "torch"])
    a.set_defaults(handler=_apply)

    e = sub.add_parser("export", help="export a .pt model to ONNX (checked with onnxruntime)")
    e.add_argument("--model", required=True)
    e.add_argument("-o", "--output", help="ONNX file (default: model path with .onnx)")
    e.set_defaults(handler=_export)


def register_bench(bench: argparse._SubParsersAction) -> None:
    """Add the filter benchmarks under ``quadteleop bench``."""
    g = bench.add_parser(
        "filter-generalization", help="paper Fig. 7: train on 5/10/20 augmented demos, test on 100"
    )
    g.add_argument("--pairs", nargs="+", default=[str(SHIPPED_PAIRS)])
    g.add_argument("--archs", nargs="+", default=["proposed", "dense", "cnn", "linear"])
    g.add_argument("--sizes", nargs="+", type=int, default=[5, 10, 20])
    g.add_argument("--n-demos", type=int, default=100)
    g.add_argument("--epochs", type=int, default=100)
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--json", action="store_true", help="print the result as JSON")
    g.set_defaults(handler=_bench_generalization)

    lat = bench.add_parser("filter-latency", help="streaming step latency, torch vs onnx")
    lat.add_argument("--model", default=str(_REPO / "models" / "filter" / "default.pt"))
    lat.add_argument("--steps", type=int, default=5000)
    lat.add_argument("--json", action="store_true")
    lat.set_defaults(handler=_bench_latency)

    ho = bench.add_parser(
        "filter-heldout", help="an expert style never used in design: network vs linear FIR"
    )
    ho.add_argument("--n-train", type=int, default=5)
    ho.add_argument("--n-test", type=int, default=12)
    ho.add_argument("--seed", type=int, default=0)
    ho.add_argument("--json", action="store_true")
    ho.set_defaults(handler=_bench_heldout)

    rt = bench.add_parser("filter-retrain", help="time to retrain on 6 pairs to the stopping rule")
    rt.add_argument("--pairs", nargs="+", default=[str(SHIPPED_PAIRS)])
    rt.add_argument("--n-pairs", type=int, default=6)
    rt.add_argument("--seed", type=int, default=0)
    rt.add_argument("--json", action="store_true")
    rt.set_defaults(handler=_bench_retrain)


def _progress_bar(total: int):
    from tqdm import tqdm

    bar = tqdm(total=total, desc="epochs", unit="ep", file=sys.stderr)

    def cb(epoch: int, n: int, tl: float, vl: float) -> None:
        bar.update(1)
        bar.set_postfix(train=f"{tl:.2e}", val=f"{vl:.2e}")

    return bar, cb


def _train(args: argparse.Namespace) -> int:
    from .train import train_filter

    bar, cb = _progress_bar(args.epochs if args.arch != "linear" else 1)
    try:
        res = train_filter(
            args.pairs,
            arch=args.arch,
            epochs=args.epochs,
            seed=args.seed,
            progress=cb,
            out=args.out,
            patience=args.patience,
            lr=args.lr,
            config={"dropout": args.dropout}
            if args.dropout is not None and args.arch != "linear"
            else None,
        )
    finally:
        bar.close()
    print(
        f"wrote {res.path} ({res.arch}, {len(res.train_losses)} epochs, best epoch "
        f"{res.best_epoch}, best val MSE {res.best_val_loss:.3e}, "
        f"{res.card['train_time_s']} s)"
    )
    if args.onnx:
        from .export import export_onnx

        print(f"wrote {export_onnx(res.path, Path(args.out).with_suffix('.onnx'))}")
    return 0


def _apply(args: argparse.Namespace) -> int:
    from ..demos.formats import read_command_csv, write_command_csv
    from . import load_filter
    from .streaming import run_filter

    take = read_command_csv(args.input)
    filt = load_filter(args.model, backend=args.backend)
    out = run_filter(filt, take.as_array())
    write_command_csv(out, args.output, t=take.t)
    print(f"wrote {args.output} ({len(take)} rows)")
    return 0


def _export(args: argparse.Namespace) -> int:
    import numpy as np
    import torch

    from .export import OnnxRunner, export_onnx
    from .model_io import load_model

    out = Path(args.output) if args.output else Path(args.model).with_suffix(".onnx")
    export_onnx(args.model, out)
    net, _arch, _cfg, _card = load_model(args.model)
    x = np.random.default_rng(0).uniform(-1, 1, (64, 2, 250)).astype(np.float32)
    with torch.no_grad():
        ref = net(torch.from_numpy(x)).numpy()
    got = OnnxRunner(out).run(x, "y")
    err = float(np.abs(ref - got).max())
    print(f"wrote {out}; onnxruntime vs torch max |diff| = {err:.2e} on 64 random windows")
    if err > 1e-5:
        print("error: ONNX output differs from torch by more than 1e-5", file=sys.stderr)
        return 1
    return 0


# ----------------------------------------------------------------------------------- benches


def generalization_experiment(
    pair_paths, archs, sizes, n_demos=100, epochs=100, seed=0, log=print
) -> dict:
    """The paper's Fig. 7 experiment plus the linear-filter symmetry case (section V-B)."""
    import numpy as np

    from ..demos.augment import augmented_set
    from ..demos.expert import make_manoeuvre
    from ..demos.formats import collect_pair_files, read_pair_csv
    from .streaming import full_window_outputs
    from .train import evaluate, train_filter

    files = collect_pair_files(pair_paths)
    pairs = [read_pair_csv(f) for f in files]
    base, seen = [], set()
    for f, p in zip(files, pairs, strict=True):  # one expert pair per manoeuvre kind
        if p.manoeuvre not in seen:
            seen.add(p.manoeuvre)
            base.append((f, p))
    demos = augmented_set([p for _, p in base], n_demos, seed=seed)
    table: dict = {}
    for arch in archs:
        table[arch] = {}
        for n in sizes:
            res = train_filter(demos[:n], arch=arch, epochs=epochs, seed=seed)
            loss = evaluate(res.model, demos)
            table[arch][str(n)] = loss
            log(
                f"{arch:9s} n={n:3d}  MSE over {n_demos} demos = {loss:.3e}  "
                f"({len(res.train_losses)} epochs, {res.card['train_time_s']} s)"
            )
    # symmetry case (section V-B): fit on a +1 -> -1 r reversal at speed, test on -1 -> +1;
    # with a pronounced dip (the paper's illustration) and with the shipped expert's style
    from quadteleop.demos import ExpertStyle

    cases = {"symmetry": ExpertStyle(r_ramp_s=0.5, dip_s=0.6, dip_depth=0.6),
             "symmetry_shipped_style": ExpertStyle()}
    sym_all: dict = {}
    for key, style in cases.items():
        fit = make_manoeuvre("reversal", v=0.8, r=1.0, style=style)
        mirror = make_manoeuvre("reversal", v=0.8, r=-1.0, style=style)
        sym = {"expert_v_min_fit": float(np.min(fit.expert.v))}
        for arch in ("linear", "proposed"):
            kw = {} if arch == "linear" else {"epochs": 25, "windows_per_epoch": 1024,
                                              "min_epochs": 25}
            res = train_filter([fit], arch=arch, seed=seed, **kw)
            out_fit = full_window_outputs(res.model, fit.novice.as_array())
            out_mir = full_window_outputs(res.model, mirror.novice.as_array())
            sym[arch] = {
                "v_min_fit": float(out_fit[:, 0].min()),
                "v_max_fit": float(out_fit[:, 0].max()),
                "v_min_mirror": float(out_mir[:, 0].min()),
                "v_max_mirror": float(out_mir[:, 0].max()),
            }
            log(
                f"{key} {arch:8s}: v on r +1->-1: min {sym[arch]['v_min_fit']:.3f} max "
                f"{sym[arch]['v_max_fit']:.3f}; on r -1->+1: min {sym[arch]['v_min_mirror']:.3f} "
                f"max {sym[arch]['v_max_mirror']:.3f} (novice v = 0.8, expert dips to "
                f"{sym['expert_v_min_fit']:.3f})"
            )
        sym_all[key] = sym
    return {
        "base_pairs": [str(f) for f, _ in base],
        "n_demos": n_demos,
        "augmentation": "delay U(0, 1 s); per-channel scale U(0.3, 1) with random sign",
        "loss": "MSE, normalised units, over every sample of all demos",
        "table": table,
        **sym_all,
    }


def _bench_generalization(args: argparse.Namespace) -> int:
    res = generalization_experiment(
        args.pairs,
        args.archs,
        args.sizes,
        args.n_demos,
        args.epochs,
        args.seed,
        log=(lambda s: print(s, file=sys.stderr)) if args.json else print,
    )
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    sizes = [str(s) for s in args.sizes]
    print(f"\nMSE over all {args.n_demos} demonstrations (normalised units)")
    print("| arch | " + " | ".join(f"{s} demos" for s in sizes) + " |")
    print("|---|" + "---|" * len(sizes))
    for arch, row in res["table"].items():
        print(f"| {arch} | " + " | ".join(f"{row[s]:.2e}" for s in sizes) + " |")
    return 0


def _bench_latency(args: argparse.Namespace) -> int:
    import time

    import numpy as np
    import torch

    from ..demos.expert import synth_pairs
    from .streaming import StreamingFilter

    torch.set_num_threads(1)
    cmds = np.concatenate([p.novice.as_array() for p in synth_pairs(8, seed=5)])
    reps = int(np.ceil((args.steps + 200) / len(cmds)))
    cmds = np.tile(cmds, (reps, 1))[: args.steps + 200]
    out = {}
    for backend in ("torch", "onnx"):
        f = StreamingFilter.from_file(args.model, backend=backend)
        wall = np.empty(len(cmds))
        cpu = np.empty(len(cmds))
        for i, (v, r) in enumerate(cmds):
            c0 = time.thread_time_ns()
            t0 = time.perf_counter_ns()
            f.step(float(v), float(r))
            wall[i] = time.perf_counter_ns() - t0
            cpu[i] = time.thread_time_ns() - c0
        wall, cpu = wall[200:] * 1e-6, cpu[200:] * 1e-6
        out[backend] = {
            "p50_ms": float(np.percentile(wall, 50)),
            "p99_ms": float(np.percentile(wall, 99)),
            "max_ms": float(wall.max()),
            "cpu_p50_ms": float(np.percentile(cpu, 50)),
            "cpu_p99_ms": float(np.percentile(cpu, 99)),
            "steps": int(wall.size),
        }
    try:
        load = os.getloadavg()[0]
    except OSError:  # pragma: no cover
        load = float("nan")
    if args.json:
        print(
            json.dumps({"model": args.model, "threads": 1, "loadavg_1min": load, **out}, indent=2)
        )
    else:
        print(f"load average (1 min) {load:.2f}; wall = perf_counter, cpu = this thread's CPU time")
        for b, s in out.items():
            print(
                f"{b:6s} step latency (1 thread, {s['steps']} steps): wall p50 {s['p50_ms']:.3f} "
                f"ms, p99 {s['p99_ms']:.3f} ms, max {s['max_ms']:.3f} ms; cpu p50 "
                f"{s['cpu_p50_ms']:.3f} ms, p99 {s['cpu_p99_ms']:.3f} ms"
            )
    return 0


def _bench_heldout(args: argparse.Namespace) -> int:
    from ..demos.expert import smooth_expert_response, synth_pairs
    from ..demos.formats import Pair
    from .train import evaluate, train_filter

    def restyle(pairs):
        return [
            Pair.from_arrays(
                p.novice.as_array(), smooth_expert_response(p.novice.as_array()), p.manoeuvre
            )
            for p in pairs
        ]

    train = restyle(synth_pairs(args.n_train, seed=1000 + args.seed))
    test = restyle(synth_pairs(args.n_test, seed=2000 + args.seed))
    out = {
        "expert": "quadteleop.demos.expert.smooth_expert_response (2nd-order v, "
        "rate-limited r, slew-proportional v dip)",
        "n_train": args.n_train,
        "n_test": args.n_test,
        "mse": {},
    }
    for arch in ("proposed", "linear"):
        res = train_filter(train, arch=arch, seed=args.seed)
        out["mse"][arch] = {"train": evaluate(res.model, train), "test": evaluate(res.model, test)}
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for arch, m in out["mse"].items():
            print(
                f"{arch:9s} MSE on {args.n_train} training pairs {m['train']:.2e}; on "
                f"{args.n_test} new novice inputs {m['test']:.2e}"
            )
    return 0


def _bench_retrain(args: argparse.Namespace) -> int:
    import time

    from ..demos.formats import collect_pair_files
    from .train import train_filter

    files = collect_pair_files(args.pairs)[: args.n_pairs]
    t0 = time.perf_counter()
    c0 = time.process_time()
    res = train_filter(files, arch="proposed", seed=args.seed)
    dt = time.perf_counter() - t0
    cpu = time.process_time() - c0
    try:
        load = os.getloadavg()[0]
    except OSError:  # pragma: no cover
        load = float("nan")
    out = {
        "pairs": [str(f) for f in files],
        "seconds": dt,
        "cpu_seconds": cpu,
        "loadavg_1min": load,
        "epochs": len(res.train_losses),
        "best_epoch": res.best_epoch,
        "best_val_mse": res.best_val_loss,
        "stopping_rule": res.card["stopping_rule"],
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(
            f"retrained on {len(files)} pairs in {dt:.1f} s wall, {cpu:.1f} s CPU, load "
            f"average {load:.2f} ({out['epochs']} epochs, best "
            f"epoch {out['best_epoch']}, best val MSE {out['best_val_mse']:.2e})"
        )
    return 0
