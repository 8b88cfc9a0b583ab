"""``quadteleop demos ...``: synthesise demonstration pairs."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``demos`` and its sub-commands."""
    p = subparsers.add_parser("demos", help="demonstration pairs (synthetic expert)")
    sub = p.add_subparsers(dest="demos_command", metavar="ACTION")
    sub.required = True
    s = sub.add_parser("synth", help="write N synthetic novice/expert pair CSVs")
    s.add_argument("--out", required=True, help="output directory")
    s.add_argument("--n", type=int, default=12, help="number of pairs (default 12)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--no-mixtures", action="store_true", help="only the three manoeuvres")
    s.set_defaults(handler=_synth)


def _synth(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from .expert import ExpertStyle, synth_pairs
    from .formats import write_pair_csv

    if args.n < 1:
        raise ValueError("--n must be at least 1")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pairs = synth_pairs(args.n, seed=args.seed, mixtures=not args.no_mixtures)
    files = []
    for i, pair in enumerate(pairs):
        f = write_pair_csv(pair, out / f"pair_{i:03d}_{pair.manoeuvre}.csv")
        files.append(f.name)
    manifest = {
        "source": "synthetic",
        "note": "Scripted expert (quadteleop.demos.expert), not a human demonstration.",
        "command": f"quadteleop demos synth --out {args.out} --n {args.n} --seed {args.seed}"
        + (" --no-mixtures" if args.no_mixtures else ""),
        "seed": args.seed,
        "n": args.n,
        "expert_style": ExpertStyle().to_dict(),
        "files": files,
    }
    (out / "synthetic.json").write_text(json.dumps(manifest, indent=2) + "\n")
    print(f"wrote {len(files)} synthetic pairs to {out}")
    return 0
