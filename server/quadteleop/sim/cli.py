"""CLI: ``walk``, ``demo``, ``gait-grid``, ``gait-calibrate``, ``bench sim-rtf`` and ``bench sim-solver``."""

from __future__ import annotations

import argparse
import json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("walk", help="stand, then walk S seconds on a constant (v, r) command")
    p.add_argument("--v", type=float, required=True, help="normalised speed v̂ in [-1, 1]")
    p.add_argument("--r", type=float, default=0.0, help="normalised turn r̂ in [-1, 1], + = right")
    p.add_argument("--seconds", type=float, default=5.0, help="walking time (s)")
    p.add_argument("--gait", default=None,
                   help="elliptic | bezier (unit weights) | learned | PATH to a library "
                        "(default: learned if shipped, else bezier)")
    p.add_argument("--gui", action="store_true", help="open the pybullet GUI")
    p.add_argument("--friction", type=float, default=None,
                   help="foot/ground friction for a sensitivity check (default 0.6)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_walk)

    g = sub.add_parser("gait-grid", help="walk every library cell and print a table")
    g.add_argument("--gaits", default="bezier,elliptic", help="comma-separated gaits")
    g.add_argument("--seconds", type=float, default=5.0)
    g.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    g.add_argument("--markdown", default=None, help="also write the table to this file")
    g.add_argument("--json", default=None, help="also write all results to this JSON file")
    g.set_defaults(handler=_grid)


    d = sub.add_parser("demo", help="drive the simulated robot through a short scripted route")
    d.add_argument("--gait", default=None, help="as for walk")
    d.add_argument("--gui", action="store_true", help="open the pybullet GUI")
    d.add_argument("--loops", type=int, default=1, help="times to run the route (0 = forever)")
    d.set_defaults(handler=_demo)

    k = sub.add_parser("gait-calibrate", help="measure and store a library's stride/turn gains")
    k.add_argument("library", help="library JSON to calibrate in place")
    k.add_argument("--unit", action="store_true", help="(re)create it as the unit-weight library")
    k.set_defaults(handler=_calibrate)


def register_bench(sub: argparse._SubParsersAction) -> None:
    b = sub.add_parser("sim-rtf", help="simulator real-time factor against pybullet's laikago")
    b.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per case")
    b.add_argument("--json", action="store_true")
    b.set_defaults(handler=_bench)
    s = sub.add_parser("sim-solver",
                       help="solver settings against a 50-iteration reference (gait and cost)")
    s.add_argument("--seconds", type=float, default=5.0, help="walking time per cell")
    s.add_argument("--gait", default=None, help="as for walk")
    s.add_argument("--json", action="store_true")
    s.set_defaults(handler=_bench_solver)


def _walk(args: argparse.Namespace) -> int:
    from quadteleop.gait.commands import check_command
    from quadteleop.gait.controller import DEFAULT_GAIT
    from quadteleop.sim.backend import PybulletBackend
    from quadteleop.sim.walk import run_walk

    check_command(args.v, args.r)
    backend = PybulletBackend(gui=args.gui, friction=args.friction)
    try:
        out = run_walk(args.v, args.r, args.seconds, args.gait or DEFAULT_GAIT, backend=backend)
    finally:
        backend.close()
    if args.json:
        print(json.dumps(out))
    else:
        m, c = out["measured"], out["commanded"]
        print(f"commanded  v={c['v']:+.2f} ({c['speed_mps']:+.3f} m/s)  r={c['r']:+.2f} "
              f"(yaw rate {c['yaw_rate']:+.3f} rad/s)  gait={out['gait']}")
        print(f"measured   forward {m['forward_speed']:+.3f} m/s  lateral {m['lateral_speed']:+.3f}"
              f" m/s  yaw rate {m['yaw_rate']:+.3f} rad/s")
        print(f"           roll amp {m['roll_amplitude']:.3f} rad  pitch amp "
              f"{m['pitch_amplitude']:.3f} rad  energy {m['energy']:.1f} J")
        print(f"fell {out['fell']}   realtime factor {out['realtime_factor']:.1f}")
    return 0


def _grid(args: argparse.Namespace) -> int:
    from quadteleop.sim.grid import format_table, run_grid

    gaits = [g.strip() for g in args.gaits.split(",") if g.strip()]
    results = run_grid(gaits, args.seconds, workers=args.workers, progress=True)
    table = format_table(results, gaits)
    print(table)
    if args.markdown:
        with open(args.markdown, "w", encoding="utf-8") as fh:
            fh.write(table + "\n")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(results, fh, indent=1)
    return 0


def _bench(args: argparse.Namespace) -> int:
    from quadteleop.sim.bench import run_rtf_benchmark

    out = run_rtf_benchmark(args.seconds)
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:>28}: {v:.2f}" if isinstance(v, float) else f"{k:>28}: {v}")
    return 0


def _bench_solver(args: argparse.Namespace) -> int:
    from quadteleop.sim.bench import SOLVER_METRICS, solver_convergence

    out = solver_convergence(args.seconds, args.gait)
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"gait {out['gait']}, {out['seconds']:g} s walks at (v, r) = "
          + ", ".join(f"({v:g}, {r:g})" for v, r in out["cells"]))
    print("mean |error| against the first setting:")
    print(f"{'setting':>8} {'physics us/tick':>16} " + " ".join(f"{k:>16}" for k in SOLVER_METRICS))
    for label, e in out["settings"].items():
        err = " ".join(f"{e['mean_abs_error'][k]:16.4f}" for k in SOLVER_METRICS)
        print(f"{label:>8} {e['physics_us_per_control_period']:16.1f} {err}")
    return 0


#: The demo route: (label, v̂, r̂, seconds)
DEMO_ROUTE = (
    ("stand", 0.0, 0.0, 1.0),
    ("forward", 0.5, 0.0, 3.0),
    ("turn right", 0.5, 0.5, 3.0),
    ("turn left", 0.5, -0.5, 3.0),
    ("backward", -0.4, 0.0, 2.0),
    ("stop", 0.0, 0.0, 2.0),
)


def _demo(args: argparse.Namespace) -> int:
    import time

    from quadteleop.gait.controller import DEFAULT_GAIT, GaitController
    from quadteleop.sim.backend import PybulletBackend

    gait = args.gait or DEFAULT_GAIT
    with PybulletBackend(gui=args.gui) as sim:
        ctl = GaitController(gait)
        print(f"quadteleop demo: Stoch 2 in pybullet, gait {gait!r}; Ctrl-C to stop")
        loop = 0
        while args.loops == 0 or loop < args.loops:
            sim.reset()
            ctl.reset()
            for label, v, r, seconds in DEMO_ROUTE:
                for _ in range(round(seconds / sim.control_dt)):
                    sim.send_joint_targets(ctl.step(v, r))
                    state = sim.step()
                    if args.gui:  # real time for a person watching
                        time.sleep(max(0.0, sim.control_dt - 0.0005))
                    if state.fell:
                        print("  the robot fell; resetting")
                        break
                x, y, _ = state.base_pos
                print(f"  {label:<10} v={v:+.1f} r={r:+.1f}  at x={x:+.2f} m y={y:+.2f} m "
                      f"yaw={state.base_rpy[2]:+.2f} rad  roll={state.base_rpy[0]:+.3f} "
                      f"pitch={state.base_rpy[1]:+.3f}")
            loop += 1
    return 0


def _calibrate(args: argparse.Namespace) -> int:
    from quadteleop.gait.library import TrajectoryLibrary
    from quadteleop.sim.calibrate import calibrate_gait

    lib = TrajectoryLibrary.unit() if args.unit else TrajectoryLibrary.load(args.library)
    lib.meta.pop("stride_gain", None)
    lib.meta.pop("turn_gain", None)
    gains = calibrate_gait(lib)
    lib.meta.update(gains)
    lib.meta["calibration"] = "quadteleop gait-calibrate (2 passes, v̂ = ±0.5 and (0.5, 0.5))"
    lib.save(args.library)
    print(json.dumps(gains))
    return 0
