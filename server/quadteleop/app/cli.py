"""``quadteleop serve``: the dashboard server (FastAPI + the 200 Hz loop + the viser scene)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("serve", help="the teleoperation server: dashboard, WebSocket, REST, viser")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1; any other needs --token)")
    p.add_argument("--port", type=int, default=8000, help="HTTP/WebSocket port (default 8000)")
    p.add_argument("--viser-port", type=int, default=8080, help="viser 3-D view port (8080)")
    p.add_argument("--backend", default="sim",
                   help="sim (pybullet, default) or udp://HOST:PORT[?mode=joint|velocity]")
    p.add_argument("--filter", dest="filter_mode", default="learned",
                   choices=("learned", "smoother", "off"), help="command filter at start")
    p.add_argument("--model", default=None, help="filter model (.pt/.onnx; default: active version)")
    p.add_argument("--gait", default="learned", help="gait: learned, bezier, elliptic or a path")
    p.add_argument("--token", default=os.environ.get("QUADTELEOP_TOKEN"),
                   help="access token (or QUADTELEOP_TOKEN); required off loopback")
    p.add_argument("--data", default=None,
                   help="data directory for takes, pairs, models (default $QUADTELEOP_DATA or "
                   "~/.local/share/quadteleop)")
    p.add_argument("--allow-origin", action="append", default=[],
                   help="another origin allowed to open the WebSocket (repeatable)")
    p.add_argument("--state-hz", type=float, default=50.0, help="state messages per second (50)")
    p.add_argument("--no-viser", action="store_true", help="do not start the viser 3-D view")
    p.add_argument("--loop-wait", default="auto", choices=("auto", "spin", "sleep"),
                   help="how the 200 Hz loop waits between ticks: spin (polls: steady timing, "
                   "one busy core), sleep, or auto (default: spin while a training job runs, "
                   "on 2+ CPUs)")
    p.set_defaults(handler=_serve)


def _serve(args: argparse.Namespace) -> int:
    import uvicorn

    from .main import create_app
    from .settings import Settings, default_data_dir

    settings = Settings(
        host=args.host, port=args.port, viser_port=args.viser_port, backend=args.backend,
        filter_mode=args.filter_mode, model=args.model, gait=args.gait,
        token=args.token or None, data_dir=Path(args.data) if args.data else default_data_dir(),
        allow_origins=tuple(args.allow_origin), state_hz=args.state_hz, viser=not args.no_viser,
        loop_wait=args.loop_wait,
    )
    app = create_app(settings)  # checks the settings: a bad one exits with a message
    shown = "localhost" if settings.host in ("127.0.0.1", "localhost") else settings.host
    q = "?token=<token>" if settings.token else ""
    print(f"quadteleop serve: dashboard  http://{shown}:{settings.port}/{q}", flush=True)
    print(f"                  API docs   http://{shown}:{settings.port}/docs", flush=True)
    print(f"                  WebSocket  ws://{shown}:{settings.port}/ws", flush=True)
    if settings.viser:
        print(f"                  3-D view   http://{shown}:{settings.viser_port}/", flush=True)
    print(f"                  backend {settings.backend}, filter {settings.filter_mode}, "
          f"data {settings.data_dir}, loop wait {settings.loop_wait_mode}", flush=True)
    config = uvicorn.Config(app, host=settings.host, port=settings.port, log_level="warning",
                            ws_max_size=1 << 20, ws_ping_interval=5.0, ws_ping_timeout=10.0)
    uvicorn.Server(config).run()
    return 0


def register_bench(bench: argparse._SubParsersAction) -> None:
    p = bench.add_parser("serve-loop", help="loop period error and server CPU, idle and with "
                         "one driver + N viewers (a real server)")
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--viewers", type=int, default=10)
    p.add_argument("--baseline-seconds", type=float, default=15.0)
    p.set_defaults(handler=_bench_loop)
    p = bench.add_parser("serve-latency", help="input-to-echo round trip against ping/pong "
                         "(a real server, one driver + N viewers)")
    p.add_argument("--seconds", type=float, default=30.0)
    p.add_argument("--viewers", type=int, default=10)
    p.set_defaults(handler=_bench_latency)
    p = bench.add_parser("scene-update", help="cost of one viser scene update (ms), with B "
                         "headless browsers watching")
    p.add_argument("--n", type=int, default=300, help="updates to time")
    p.add_argument("--browsers", type=int, default=0)
    p.set_defaults(handler=_bench_scene)


def _bench_scene(args: argparse.Namespace) -> int:
    import json

    from .scene import scene_update_cost

    print(json.dumps(scene_update_cost(args.n, browsers=args.browsers), indent=2))
    return 0


def _bench_loop(args: argparse.Namespace) -> int:
    import json

    from .bench import serve_loop

    print(json.dumps(serve_loop(args.seconds, args.viewers, args.baseline_seconds), indent=2))
    return 0


def _bench_latency(args: argparse.Namespace) -> int:
    import json

    from .bench import serve_latency

    print(json.dumps(serve_latency(args.seconds, args.viewers), indent=2))
    return 0
