"""``quadteleop bench serve-train``: the loop's timing while the server retrains the filter.

Wiring: add ``"quadteleop.app.teach_cli"`` to ``COMMAND_MODULES`` in ``quadteleop/cli.py``.
"""

from __future__ import annotations

import argparse


def register_bench(bench: argparse._SubParsersAction) -> None:
    p = bench.add_parser("serve-train", help="loop period error while the server retrains the "
                         "filter on 6 pairs, and the retrain time without the loop")
    p.add_argument("--n-pairs", type=int, default=6, help="synthetic pairs to train on (6)")
    p.add_argument("--baseline-seconds", type=float, default=15.0,
                   help="driving without a job, for comparison (15 s)")
    p.add_argument("--max-epochs", type=int, default=None,
                   help="epoch budget (default: the library's stopping rule, at most 100)")
    p.add_argument("--no-viser", action="store_true", help="run the server without viser")
    p.add_argument("--pin-web", action="store_true",
                   help="experiment: pin the web process to the last CPU (CPU 0: the loop only)")
    p.add_argument("--loop-nice", type=int, default=None,
                   help="experiment: renice the loop process (negative needs root)")
    p.add_argument("--loop-wait", default="auto", choices=("auto", "spin", "sleep"),
                   help="the server's --loop-wait (auto: spin while the job runs)")
    p.set_defaults(handler=_bench_serve_train)


def _bench_serve_train(args: argparse.Namespace) -> int:
    import json

    from .bench_train import serve_train

    out = serve_train(n_pairs=args.n_pairs, baseline_s=args.baseline_seconds,
                      viser=not args.no_viser, max_epochs=args.max_epochs,
                      loop_nice=args.loop_nice, pin_web=args.pin_web,
                      loop_wait=args.loop_wait)
    print(json.dumps(out, indent=2))
    return 0 if out["target_met"] else 1
