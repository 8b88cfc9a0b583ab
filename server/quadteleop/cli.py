"""Command-line entry point: thin wrappers over the library.

Each domain package owns its sub-commands in a ``cli`` module that exposes
``register(subparsers)`` (top-level commands) and optionally
``register_bench(bench_subparsers)`` (entries under ``quadteleop bench``).
Handlers import their heavy dependencies (torch, pybullet) lazily so that
``quadteleop --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

#: Modules that contribute sub-commands, in the order they appear in ``--help``.
COMMAND_MODULES: tuple[str, ...] = (
    "quadteleop.sim.cli",
    "quadteleop.gaitlearn.cli",
    "quadteleop.demos.cli",
    "quadteleop.filter.cli",
    "quadteleop.evaluation.cli",
    "quadteleop.app.cli",
    "quadteleop.app.teach_cli",
    "quadteleop.bridge.cli",
)


def build_parser() -> argparse.ArgumentParser:
    """Build the full ``quadteleop`` argument parser."""
    parser = argparse.ArgumentParser(
        prog="quadteleop",
        description="Stoch 2 teleoperation: simulator, gait library, learned command filter.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    bench = sub.add_parser("bench", help="benchmarks (speed, generalisation)")
    bench_sub = bench.add_subparsers(dest="bench", metavar="BENCHMARK")
    bench_sub.required = True
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:  # a domain package not built yet
            if exc.name and (name == exc.name or name.startswith(exc.name + ".")):
                continue
            raise
        if hasattr(module, "register"):
            module.register(sub)
        if hasattr(module, "register_bench"):
            module.register_bench(bench_sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    handler = getattr(args, "handler", None)
    if handler is None:
        parser.print_help()
        return 2
    try:
        result = handler(args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except (ValueError, FileNotFoundError) as exc:
        print(f"quadteleop: error: {exc}", file=sys.stderr)
        return 2
    return int(result or 0)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
