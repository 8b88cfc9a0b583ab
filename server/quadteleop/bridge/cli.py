"""CLI: ``fake-robot`` (the bridge's peer) and ``bench bridge``."""

from __future__ import annotations

import argparse
import json
import signal
import sys


def parse_listen(text: str) -> tuple[str, int]:
    """``HOST:PORT`` → (host, port); port 0 picks a free one. ``ValueError`` if malformed."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or int(port) > 65535:
        raise ValueError(f"--listen needs HOST:PORT, got {text!r}")
    return host, int(port)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("fake-robot",
                       help="the pybullet Stoch 2 behind the UDP bridge protocol (the peer)")
    p.add_argument("--listen", default="127.0.0.1:9870", help="HOST:PORT to listen on")
    p.add_argument("--mode", choices=("joint", "velocity"), default="joint")
    p.add_argument("--loss", type=float, default=0.0,
                   help="drop probability per packet, each direction (0..1)")
    p.add_argument("--delay", type=float, default=0.0, help="one-way delay (ms), each direction")
    p.add_argument("--jitter", type=float, default=0.0, help="± uniform delay jitter (ms)")
    p.add_argument("--seed", type=int, default=None, help="impairment random seed")
    p.add_argument("--gait", default="learned", help="gait of the on-board controller "
                   "(velocity mode)")
    p.add_argument("--seconds", type=float, default=None, help="exit after this many seconds")
    p.set_defaults(handler=_fake_robot)


def register_bench(sub: argparse._SubParsersAction) -> None:
    b = sub.add_parser("bridge", help="bridge round-trip time on loopback and its share of a "
                       "tick, against the embedded simulator")
    b.add_argument("--seconds", type=float, default=10.0, help="walking time (s)")
    b.add_argument("--mode", choices=("joint", "velocity"), default="joint")
    b.add_argument("--loss", type=float, default=0.0)
    b.add_argument("--delay", type=float, default=0.0, help="ms")
    b.add_argument("--jitter", type=float, default=0.0, help="ms")
    b.set_defaults(handler=_bench)


def _fake_robot(args: argparse.Namespace) -> int:
    from quadteleop.bridge.fakerobot import FakeRobot

    listen = parse_listen(args.listen)
    robot = FakeRobot(listen, mode=args.mode, loss=args.loss, delay_ms=args.delay,
                      jitter_ms=args.jitter, seed=args.seed, gait=args.gait)
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: robot.stop())
    host, port = robot.address
    print(f"fake-robot listening on {host}:{port} mode={args.mode} loss={args.loss} "
          f"delay={args.delay}ms jitter={args.jitter}ms", flush=True)
    try:
        counts = robot.run(args.seconds)
    finally:
        robot.close()
    print("fake-robot counts " + json.dumps(counts), flush=True)
    sys.stdout.flush()
    return 0


def _bench(args: argparse.Namespace) -> int:
    from quadteleop.bridge.bench import run_bridge_bench

    print(json.dumps(run_bridge_bench(args.seconds, args.mode, args.loss, args.delay,
                                      args.jitter)))
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m quadteleop.bridge.cli fake-robot …`` (before the top-level CLI lists this
    module) runs the same handlers."""
    parser = argparse.ArgumentParser(prog="quadteleop-bridge")
    sub = parser.add_subparsers(dest="command", required=True)
    register(sub)
    bench = sub.add_parser("bench")
    register_bench(bench.add_subparsers(dest="bench", required=True))
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except ValueError as exc:
        print(f"quadteleop: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
