"""Walking experiments: a standing start, then a constant command, measured over a steady window.

Measurement window ("steady part"): the last 60 % of the walking time (for 5 s of walking,
seconds 2 to 5 after the command starts), so the start-up transient is left out.

* speeds (m/s): mean base velocity in the yaw-aligned heading frame (forward, lateral-left);
* yaw rate (rad/s, z-up): unwrapped yaw change over the window divided by its length;
* amplitude (rad): half the peak-to-peak of roll / pitch over the window; RMS about zero;
* energy (J): Σ|ω τ| Δt over the window; lateral drift: sideways displacement over the whole
  walk, in the starting heading frame, as a fraction of the distance travelled;
* fell: the backend's fall rule at any time; realtime factor: simulated / wall seconds.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from quadteleop.gait.commands import to_physical
from quadteleop.gait.controller import GaitController
from quadteleop.gait.library import TrajectoryLibrary
from quadteleop.sim.backend import PybulletBackend

STEADY_FRACTION = 0.6
STAND_SECONDS = 1.0


@dataclass
class WalkTrace:
    """Per-tick series of one walk (for plots and the ARS objective)."""

    t: list[float] = field(default_factory=list)
    roll: list[float] = field(default_factory=list)
    pitch: list[float] = field(default_factory=list)
    yaw: list[float] = field(default_factory=list)
    forward: list[float] = field(default_factory=list)
    lateral: list[float] = field(default_factory=list)
    energy: list[float] = field(default_factory=list)
    x: list[float] = field(default_factory=list)
    y: list[float] = field(default_factory=list)


def run_walk(
    v: float,
    r: float,
    seconds: float = 5.0,
    gait: str | TrajectoryLibrary = "bezier",
    backend: PybulletBackend | None = None,
    stand_seconds: float = STAND_SECONDS,
    controller: GaitController | None = None,
    stop_on_fall: bool = True,
    trace: WalkTrace | None = None,
) -> dict:
    """Stand for ``stand_seconds``, walk ``seconds`` at (v̂, r̂); return the measurements.

    The dict has ``commanded``, ``measured``, ``fell``, ``fall_time`` and ``realtime_factor``
    (the JSON that ``quadteleop walk --json`` prints).
    """
    if seconds <= 0:
        raise ValueError("--seconds must be positive")
    cmd = to_physical(v, r)
    own = backend is None
    sim = backend or PybulletBackend()
    ctl = controller or GaitController(gait)
    ctl.reset()
    tr = trace if trace is not None else WalkTrace()
    try:
        state = sim.reset()
        n_stand = round(stand_seconds / sim.control_dt)
        n_walk = round(seconds / sim.control_dt)
        start_steady = n_walk - round(STEADY_FRACTION * n_walk)
        fall_time = None
        start_pos = start_yaw = None
        wall0 = time.perf_counter()
        for k in range(n_stand + n_walk):
            walking = k >= n_stand
            q = ctl.step(v if walking else 0.0, r if walking else 0.0, sim.control_dt)
            sim.send_joint_targets(q)
            state = sim.step()
            if walking:
                if start_pos is None:
                    start_pos, start_yaw = state.base_pos.copy(), float(state.base_rpy[2])
                fwd, lat = state.heading_velocity()
                tr.t.append(state.t)
                tr.roll.append(float(state.base_rpy[0]))
                tr.pitch.append(float(state.base_rpy[1]))
                tr.yaw.append(float(state.base_rpy[2]))
                tr.forward.append(fwd)
                tr.lateral.append(lat)
                tr.energy.append(state.energy)
                tr.x.append(float(state.base_pos[0]))
                tr.y.append(float(state.base_pos[1]))
            if state.fell and fall_time is None:
                fall_time = state.t
                if stop_on_fall:
                    break
        wall = time.perf_counter() - wall0
        sim_seconds = state.t
    finally:
        if own:
            sim.close()
    measured = measure(tr, start_steady, start_pos, start_yaw)
    return {
        "commanded": cmd.as_dict(),
        "gait": ctl.kind if ctl.library is None else ctl.library.meta.get("name", ctl.kind),
        "seconds": seconds,
        "measured": measured,
        "fell": fall_time is not None,
        "fall_time": fall_time,
        "realtime_factor": sim_seconds / wall if wall > 0 else float("inf"),
    }


def measure(tr: WalkTrace, start_steady: int, start_pos, start_yaw) -> dict:
    """Steady-window statistics of a trace (see the module docstring)."""
    n = len(tr.t)
    if n < 2 or start_steady >= n - 1:
        nan = float("nan")
        keys = ("forward_speed", "lateral_speed", "yaw_rate", "roll_amplitude",
                "pitch_amplitude", "roll_rms", "pitch_rms", "energy", "lateral_drift")
        return {k: nan for k in keys}
    s = slice(start_steady, n)
    roll, pitch = np.asarray(tr.roll[s]), np.asarray(tr.pitch[s])
    yaw = np.unwrap(np.asarray(tr.yaw[s]))
    duration = tr.t[n - 1] - tr.t[start_steady]
    dx, dy = tr.x[-1] - start_pos[0], tr.y[-1] - start_pos[1]
    c, sn = np.cos(start_yaw), np.sin(start_yaw)
    along, side = c * dx + sn * dy, -sn * dx + c * dy
    dist = float(np.hypot(dx, dy))
    return {
        "forward_speed": float(np.mean(tr.forward[s])),
        "lateral_speed": float(np.mean(tr.lateral[s])),
        "yaw_rate": float((yaw[-1] - yaw[0]) / duration),
        "roll_amplitude": float(np.ptp(roll) / 2),
        "pitch_amplitude": float(np.ptp(pitch) / 2),
        "roll_rms": float(np.sqrt(np.mean(roll**2))),
        "pitch_rms": float(np.sqrt(np.mean(pitch**2))),
        "energy": float(np.sum(tr.energy[s])),
        "distance": dist,
        "displacement_forward": float(along),
        "lateral_drift": float(abs(side) / dist) if dist > 1e-6 else 0.0,
    }
